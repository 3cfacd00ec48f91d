//! The codec every tgpo service uses: prost's, except that a message that cannot be decoded is
//! refused with INVALID_ARGUMENT (the sender's fault, not the server's) and counted, so that
//! status can report malformed input from clients that are not ours.

use std::marker::PhantomData;
use std::sync::atomic::{AtomicU64, Ordering};

use prost::Message;
use tonic::codec::{BufferSettings, Codec, DecodeBuf, Decoder};
use tonic::Status;
use tonic_prost::{ProstCodec, ProstDecoder, ProstEncoder};

static MALFORMED: AtomicU64 = AtomicU64::new(0);

/// Messages this process could not decode, over all services, since start.
pub fn malformed_count() -> u64 {
    MALFORMED.load(Ordering::Relaxed)
}

#[derive(Debug, Clone, Default)]
pub struct TgpoCodec<T, U>(PhantomData<(T, U)>);

impl<T, U> Codec for TgpoCodec<T, U>
where
    T: Message + Send + 'static,
    U: Message + Default + Send + 'static,
{
    type Encode = T;
    type Decode = U;
    type Encoder = ProstEncoder<T>;
    type Decoder = TgpoDecoder<U>;

    fn encoder(&mut self) -> Self::Encoder {
        ProstCodec::<T, U>::raw_encoder(BufferSettings::default())
    }

    fn decoder(&mut self) -> Self::Decoder {
        TgpoDecoder(ProstCodec::<T, U>::raw_decoder(BufferSettings::default()))
    }
}

pub struct TgpoDecoder<U>(ProstDecoder<U>);

impl<U: Message + Default> Decoder for TgpoDecoder<U> {
    type Item = U;
    type Error = Status;

    fn decode(&mut self, buf: &mut DecodeBuf<'_>) -> Result<Option<U>, Status> {
        self.0.decode(buf).map_err(|s| {
            MALFORMED.fetch_add(1, Ordering::Relaxed);
            let name = std::any::type_name::<U>().rsplit("::").next().unwrap_or("message");
            Status::invalid_argument(format!("malformed {name}: {}", s.message()))
        })
    }

    fn buffer_settings(&self) -> BufferSettings {
        self.0.buffer_settings()
    }
}
