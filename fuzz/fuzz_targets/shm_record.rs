#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| tgpo_tests::fuzz::shm_record(data));
