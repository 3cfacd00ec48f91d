#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| tgpo_tests::fuzz::policy_blob(data));
