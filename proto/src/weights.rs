//! Policy weights over iceoryx2 for actors on the learner's host: one publish-subscribe service
//! whose samples are the weights blob with its version in the header. History 1 gives a new
//! subscriber the current weights; safe overflow lets the learner publish without waiting for
//! an actor that is busy with an episode (it only ever needs the newest weights).

use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

type Svc = ipc::Service;

fn open(
    node: &Node<Svc>,
    service: &str,
) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<Svc, [u8], u64>, String> {
    let name = ServiceName::new(service).map_err(|e| format!("{service}: {e:?}"))?;
    node.service_builder(&name)
        .publish_subscribe::<[u8]>()
        .user_header::<u64>()
        .history_size(1)
        .subscriber_max_buffer_size(2)
        .subscriber_max_borrowed_samples(2)
        .enable_safe_overflow(true)
        .max_publishers(2)
        .max_subscribers(64)
        .max_nodes(128)
        .open_or_create()
        .map_err(|e| format!("{service}: {e:?}"))
}

fn node(service: &str) -> Result<Node<Svc>, String> {
    NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Svc>()
        .map_err(|e| format!("{service}: {e:?}"))
}

/// The learner's side.
pub struct WeightsPublisher {
    publisher: Publisher<Svc, [u8], u64>,
    _node: Node<Svc>,
}

impl WeightsPublisher {
    /// `max_bytes`: the blob's size now (the data segment grows if the blob does).
    pub fn open(service: &str, max_bytes: usize) -> Result<Self, String> {
        let node = node(service)?;
        let publisher = open(&node, service)?
            .publisher_builder()
            .initial_max_slice_len(max_bytes.max(1))
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(|e| format!("{service}: {e:?}"))?;
        Ok(Self { publisher, _node: node })
    }

    /// Connects subscribers that came since the last publish and hands them the newest
    /// weights (history 1): a relay calls it between versions, so that an actor that starts
    /// while the learner is idle gets the weights at once.
    pub fn connect_new_subscribers(&self) -> Result<(), String> {
        use iceoryx2::port::update_connections::UpdateConnections;
        self.publisher.update_connections().map_err(|e| format!("weights: {e:?}"))
    }

    pub fn publish(&self, version: u64, blob: &[u8]) -> Result<(), String> {
        let mut s = self.publisher.loan_slice_uninit(blob.len()).map_err(|e| format!("weights: {e:?}"))?;
        *s.user_header_mut() = version;
        s.write_from_slice(blob).send().map_err(|e| format!("weights: {e:?}"))?;
        Ok(())
    }
}

/// An actor's side.
pub struct WeightsSubscriber {
    sub: Subscriber<Svc, [u8], u64>,
    _node: Node<Svc>,
}

impl WeightsSubscriber {
    pub fn open(service: &str) -> Result<Self, String> {
        let node = node(service)?;
        let sub = open(&node, service)?
            .subscriber_builder()
            .history_request(1)
            .create()
            .map_err(|e| format!("{service}: {e:?}"))?;
        Ok(Self { sub, _node: node })
    }

    /// The newest weights received since the last call, if any.
    pub fn latest(&self) -> Result<Option<(u64, Vec<u8>)>, String> {
        let mut newest = None;
        while let Some(s) = self.sub.receive().map_err(|e| format!("weights: {e:?}"))? {
            newest = Some((*s.user_header(), s.payload().to_vec()));
        }
        Ok(newest)
    }
}
