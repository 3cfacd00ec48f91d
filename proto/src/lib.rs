//! tgpo wire contract: the gRPC protos and the shared-memory payload (to come with the replay issue).
