//! Rules of the code base checked over the source: each is a piece of code that may appear only
//! in the one place that owns the concept, so a second copy fails here naming the file and the
//! line. Comments are not code and are not searched.

use std::path::{Path, PathBuf};

/// One rule: `needle` (a piece of code) may appear only in the files `owners` (paths from the
/// workspace root), within the files under `scope`.
struct Rule {
    needle: &'static str,
    scope: &'static [&'static str],
    owners: &'static [&'static str],
    why: &'static str,
}

const RULES: &[Rule] = &[
    // the plan, taken once
    Rule {
        needle: "layout.grid(",
        scope: &["src", "formats"],
        owners: &["src/pyramid/plan.rs", "src/container/header.rs"],
        why: "a level's brick grid is the plan's (`Level::brick_grid`); only the plan and the \
              header check that records it derive it",
    },
    Rule {
        needle: "stored_dims(",
        scope: &["src", "formats"],
        owners: &["src/pyramid/plan.rs"],
        why: "stored brick dims come from `Plan::brick_dims` / `BrickLayout::brick_dims`",
    },
    Rule {
        needle: "+ 2 * g as",
        scope: &["src/pyramid", "src/render"],
        owners: &[],
        why: "a brick's stored dims (core plus ghosts) come from `BrickLayout::brick_dims`",
    },
    Rule {
        needle: "pub brick_size:",
        scope: &["src/render"],
        owners: &[],
        why: "the renderer reads the brick layout from the container's `Plan` \
              (`VolumeInfo::plan`), not from copies of its fields",
    },
    Rule {
        needle: "pub levels:",
        scope: &["src/render"],
        owners: &[],
        why: "the renderer reads the levels from `VolumeInfo::plan`",
    },
    Rule {
        needle: "grid[0] as usize * (",
        scope: &[
            "src/render/cull.rs",
            "src/render/cache.rs",
            "src/render/renderer.rs",
        ],
        owners: &[],
        why: "a brick's index within its level comes from `Plan::brick_index`",
    },
    Rule {
        needle: "grid[0] as i64 * (",
        scope: &[
            "src/render/cull.rs",
            "src/render/cache.rs",
            "src/render/renderer.rs",
        ],
        owners: &[],
        why: "a brick's index within its level comes from `Plan::brick_index`",
    },
    Rule {
        needle: "div_ceil(info.brick_size",
        scope: &["src/render"],
        owners: &[],
        why: "a level's brick grid is the plan's, validated where the plan is made",
    },
    // a narrow kernel
    Rule {
        needle: "Avx2::new(",
        scope: &["src"],
        owners: &["src/render/kernel/mod.rs"],
        why: "the frame's kernel is chosen in one place, `kernel::choose`",
    },
    Rule {
        needle: "_mm256_",
        scope: &["src"],
        owners: &["src/render/kernel/avx2.rs"],
        why: "8-wide code lives in the kernel; everything else is written once over `lanes::Lanes`",
    },
    Rule {
        needle: "fn lerp",
        scope: &["src/render"],
        owners: &["src/render/kernel/lane_math.rs"],
        why: "the trilinear lerps are written once, `lane_math::lerp3`, for both kernels",
    },
    Rule {
        needle: "as f64) * 0.5",
        scope: &["src/render/kernel"],
        owners: &[],
        why: "a central difference is `lane_math::half_diff`, for both kernels",
    },
    Rule {
        needle: "fn max_sse",
        scope: &["src/render"],
        owners: &[],
        why: "a position is clamped by `lane_math::locate` over `Lanes::max`/`min`",
    },
    Rule {
        needle: "fn kept_max",
        scope: &["src/render"],
        owners: &["src/render/integrators/mip.rs"],
        why: "the maximum reduction is `mip`'s, written once",
    },
    Rule {
        needle: "fn first_at_or_above",
        scope: &["src/render"],
        owners: &["src/render/integrators/iso.rs"],
        why: "the first-hit reduction is `iso`'s, written once",
    },
    Rule {
        needle: ".t *= 1.0 -",
        scope: &["src/render"],
        owners: &["src/render/integrators/mod.rs"],
        why: "front-to-back compositing is `Accum::add`, used through the one fold `composite`",
    },
    Rule {
        needle: "fn shade",
        scope: &["src/render"],
        owners: &["src/render/shading.rs"],
        why: "Blinn-Phong has one implementation, `RayShading::shade_lanes`",
    },
    Rule {
        needle: "brick_size.get() as u64 + 4",
        scope: &["src"],
        owners: &[],
        why: "the ghost width is `pyramid::plan::GHOST_DEFAULT` (or the layout's `ghost()`)",
    },
    // the image and its colour encoding: one crate, `volbrick-film`
    Rule {
        needle: "12.92",
        scope: &["src", "formats"],
        owners: &["src/film/srgb.rs"],
        why: "the sRGB transfer curves are `volbrick_film::srgb`, used by render and compare",
    },
    Rule {
        needle: "powf(2.4)",
        scope: &["src", "formats"],
        owners: &["src/film/srgb.rs"],
        why: "sRGB decoding is `volbrick_film::srgb::decode` / `to_linear`",
    },
    Rule {
        needle: "struct Film",
        scope: &["src", "formats"],
        owners: &["src/film/film.rs"],
        why: "the rendered image is `volbrick_film::Film`",
    },
    Rule {
        needle: "fn to_srgb8",
        scope: &["src", "formats"],
        owners: &["src/film/film.rs"],
        why: "a film's 8-bit sRGB pixels are `Film::to_srgb8`",
    },
    // render's values checked once
    Rule {
        needle: "MAX_FRAMES",
        scope: &["src"],
        owners: &["src/render/scene_check.rs", "src/render/lib.rs"],
        why: "the frame count is checked once, by `Scene::check` (`RenderOptions::new`)",
    },
    Rule {
        needle: "film::check_size(",
        scope: &["src"],
        owners: &[
            "src/render/scene_check.rs",
            "src/render/frame_plan.rs",
            "src/tradeoff/mod.rs",
        ],
        why: "a requested image size is checked by `Scene::check`; the frame plan checks the \
              size it derives for a slice, `tradeoff` the sizes it sweeps",
    },
    Rule {
        needle: "MAX_SUBFRAMES",
        scope: &["src"],
        owners: &["src/render/progressive.rs"],
        why: "the subframe count is checked by `progressive::check_subframes`",
    },
    Rule {
        needle: "value_parser!(u32).range",
        scope: &["src/render_front"],
        owners: &[],
        why: "render's counts are checked by `RenderRequest::new` / `Scene::check`, so an \
              error names the flag or the scene field alike",
    },
    Rule {
        needle: ".check()?",
        scope: &["src/render", "src/render_front", "src/cli", "src/regress"],
        owners: &["src/render/job.rs", "src/render/frame_plan.rs"],
        why: "a scene is checked by `RenderOptions::new` (and by the frame plan for library \
              callers), the same function `Scene::check`",
    },
    Rule {
        needle: "fn goal(",
        scope: &["src"],
        owners: &[],
        why: "`max_error` / `budget` are checked in `Scene::check`",
    },
];

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    if dir.is_file() {
        out.push(dir.to_path_buf());
        return;
    }
    let Ok(rd) = std::fs::read_dir(dir) else {
        return;
    };
    let mut entries: Vec<PathBuf> = rd.map(|e| e.unwrap().path()).collect();
    entries.sort();
    for p in entries {
        let name = p.file_name().unwrap().to_string_lossy().to_string();
        if p.is_dir() {
            if name != "target" && name != "fuzz" {
                rust_files(&p, out);
            }
        } else if name.ends_with(".rs") {
            out.push(p);
        }
    }
}

/// The code of `src` without comments: `//` to the end of the line (outside strings) and
/// `/* … */`.
fn code(src: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut block = 0usize;
    for line in src.lines() {
        let c: Vec<char> = line.chars().collect();
        let mut s = String::new();
        let (mut i, mut in_str) = (0, false);
        while i < c.len() {
            if block > 0 {
                if c[i] == '*' && c.get(i + 1) == Some(&'/') {
                    block -= 1;
                    i += 2;
                } else {
                    i += 1;
                }
                continue;
            }
            if in_str {
                if c[i] == '\\' {
                    s.push(c[i]);
                    i += 1;
                } else if c[i] == '"' {
                    in_str = false;
                }
            } else if c[i] == '"' {
                in_str = true;
            } else if c[i] == '/' && c.get(i + 1) == Some(&'/') {
                break;
            } else if c[i] == '/' && c.get(i + 1) == Some(&'*') {
                block += 1;
                i += 2;
                continue;
            }
            if i < c.len() {
                s.push(c[i]);
            }
            i += 1;
        }
        out.push(s);
    }
    out
}

/// The violations of `rules` in `files` (path from the root, source): "path:line: why".
fn violations(rules: &[Rule], files: &[(String, String)]) -> Vec<String> {
    let mut found = Vec::new();
    for r in rules {
        for (path, src) in files {
            let in_scope = r
                .scope
                .iter()
                .any(|s| path == s || path.starts_with(&format!("{s}/")));
            if !in_scope || r.owners.contains(&path.as_str()) || path.ends_with("/tests.rs") {
                continue;
            }
            for (n, line) in code(src).iter().enumerate() {
                if line.contains(r.needle) {
                    found.push(format!("{path}:{}: `{}`: {}", n + 1, r.needle, r.why));
                }
            }
        }
    }
    found
}

#[test]
fn each_concept_is_computed_in_its_one_place() {
    let root = root();
    let mut paths = Vec::new();
    rust_files(&root.join("src"), &mut paths);
    rust_files(&root.join("formats"), &mut paths);
    assert!(paths.len() > 50, "found only {} source files", paths.len());
    let files: Vec<(String, String)> = paths
        .iter()
        .map(|p| {
            let rel = p
                .strip_prefix(&root)
                .unwrap()
                .to_string_lossy()
                .replace('\\', "/");
            (rel, std::fs::read_to_string(p).unwrap())
        })
        .collect();
    for r in RULES {
        for o in r.owners {
            assert!(
                files
                    .iter()
                    .any(|(p, s)| p == o && code(s).iter().any(|l| l.contains(r.needle))),
                "rule `{}`: its owner {o} no longer holds it; update the rule",
                r.needle
            );
        }
    }
    let v = violations(RULES, &files);
    assert!(
        v.is_empty(),
        "computed outside its one place:\n{}",
        v.join("\n")
    );
}

#[test]
fn a_second_copy_is_found_and_comments_are_not_code() {
    let rules = [Rule {
        needle: "layout.grid(",
        scope: &["src"],
        owners: &["src/pyramid/plan.rs"],
        why: "test",
    }];
    let files = vec![
        ("src/pyramid/plan.rs".to_string(), "let g = layout.grid(d);".to_string()),
        (
            "src/render/cull.rs".to_string(),
            "// layout.grid( in a comment\n/* layout.grid( */ let s = \"// not a comment\";\nlet g = layout.grid(dims);"
                .to_string(),
        ),
        ("formats/raw/src/lib.rs".to_string(), "let g = layout.grid(d);".to_string()),
    ];
    let v = violations(&rules, &files);
    assert_eq!(v.len(), 1, "{v:?}");
    assert!(v[0].starts_with("src/render/cull.rs:3:"), "{v:?}");
}

/// The test files that `cargo test` builds: with `autotests = false` (Cargo.toml), a file in
/// tests/ is compiled only as a module of tests/main.rs or as a `[[test]]` of its own, so a new
/// file that is neither would never run.
fn unbuilt_test_files(main_rs: &str, cargo_toml: &str, files: &[String]) -> Vec<String> {
    files
        .iter()
        .filter(|f| f.as_str() != "main.rs")
        .filter(|f| {
            let module = f.trim_end_matches(".rs");
            !main_rs
                .lines()
                .any(|l| l.trim() == format!("mod {module};"))
                && !cargo_toml
                    .lines()
                    .any(|l| l.trim() == format!("path = \"tests/{f}\""))
        })
        .cloned()
        .collect()
}

#[test]
fn every_test_file_is_built() {
    let main_rs = std::fs::read_to_string(root().join("tests/main.rs")).unwrap();
    let cargo_toml = std::fs::read_to_string(root().join("Cargo.toml")).unwrap();
    assert!(cargo_toml.contains("autotests = false"));
    let files: Vec<String> = std::fs::read_dir(root().join("tests"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".rs"))
        .collect();
    assert!(files.len() > 40, "{files:?}");
    let bad = unbuilt_test_files(&main_rs, &cargo_toml, &files);
    assert!(
        bad.is_empty(),
        "tests/{}: neither a `mod` of tests/main.rs nor a [[test]] in Cargo.toml, so never built",
        bad.join(", tests/")
    );
    // and the check itself finds one
    let with_new = [files.clone(), vec!["new_file.rs".to_string()]].concat();
    assert_eq!(
        unbuilt_test_files(&main_rs, &cargo_toml, &with_new),
        ["new_file.rs"]
    );
}
