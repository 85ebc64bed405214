//! Rover-configuration sections as TOML text: parsing and validation never panic, and a
//! configuration that validates builds a georeferencer.
#![no_main]
use libfuzzer_sys::fuzz_target;
use lidarnav_georef::{BaseConfig, GeorefConfig, Settings, WireGeoreferencer};
use lidarnav_sync::SyncConfig;

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
#[derive(Default)]
struct File {
    base: BaseConfig,
    sync: SyncConfig,
    georef: GeorefConfig,
    mounts: lidarnav_core::Mounts,
}

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(f) = toml::from_str::<File>(text) else {
        return;
    };
    let s = Settings {
        mounts: f.mounts,
        base: f.base,
        sync: f.sync,
        georef: f.georef,
    };
    let valid = s.validate().is_ok();
    assert_eq!(valid, WireGeoreferencer::new(&s).is_ok());
});
