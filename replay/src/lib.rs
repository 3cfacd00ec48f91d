//! tgpo replay service: phase tables, rate limiting, ingest, checkpoints (to come with its issue).
