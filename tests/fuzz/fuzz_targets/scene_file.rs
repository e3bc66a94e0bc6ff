//! scene_file: arbitrary bytes as a render scene, JSON or TOML by the first byte's low bit.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let ext = if data.first().is_some_and(|b| b & 1 == 1) {
        "toml"
    } else {
        "json"
    };
    let p = volbrick_fuzz::scratch(data, ext);
    if let Ok(scene) = volbrick::render::scene::Scene::load(&p) {
        let _ = serde_json::to_string(&scene);
    }
});
