//! `inspect --map / --histogram / --html`: pictures checked pixel by pixel against containers
//! whose bricks and histograms the test knows.
use crate::common;
use common::*;
use std::path::{Path, PathBuf};
use volbrick::container::ContainerReader;
use volbrick::inspect::histogram;
use volbrick::inspect::map::{self, MapOptions};
use volbrick::inspect::Stat;

const NX: usize = 96;
const NY: usize = 64;
const NZ: usize = 16;

/// A 96×64×16 u8 volume in 16³ bricks (grid 6×4×1 at level 0) whose brick columns are, by x:
/// 0–1 all zero with their ghosts (absent: constant at the volume minimum), 3 all 77 with its
/// ghosts (constant), 2, 4, 5 noise in 1..=255 (stored).
fn layout_volume(dir: &Path) -> PathBuf {
    let mut v = vec![0u8; NX * NY * NZ];
    let mut seed = 12345u32;
    for z in 0..NZ {
        for y in 0..NY {
            for x in 0..NX {
                seed = seed.wrapping_mul(1_103_515_245).wrapping_add(12345);
                let noise = 1 + ((seed >> 16) % 255) as u8;
                v[(z * NY + y) * NX + x] = match x {
                    0..34 => 0,
                    46..66 => 77,
                    _ => noise,
                };
            }
        }
    }
    let raw = dir.join("layout.raw");
    std::fs::write(&raw, v).unwrap();
    let out = dir.join("layout.vbk");
    ok(&[
        "convert",
        s(&raw),
        "--dims",
        "96,64,16",
        "--type",
        "u8",
        "--brick-size",
        "16",
        "--codec",
        "zstd",
        "--no-fsync",
        "-q",
        "-o",
        s(&out),
    ]);
    out
}

fn load_png(p: &Path) -> image::RgbImage {
    image::open(p).unwrap().to_rgb8()
}

/// Pixel centre of brick column `i`, row `j` and a margin inside it, from the frame alone.
fn brick_box(frame: [i32; 4], i: usize, j: usize) -> (i32, i32, i32, i32) {
    let w = (frame[2] - frame[0]) as f64;
    let h = (frame[3] - frame[1]) as f64;
    let x0 = frame[0] as f64 + w * (i * 16) as f64 / NX as f64;
    let x1 = frame[0] as f64 + w * ((i + 1) * 16) as f64 / NX as f64;
    let y0 = frame[1] as f64 + h * (j * 16) as f64 / NY as f64;
    let y1 = frame[1] as f64 + h * ((j + 1) * 16) as f64 / NY as f64;
    // stay 6 pixels clear of the grid lines
    (x0 as i32 + 6, y0 as i32 + 6, x1 as i32 - 6, y1 as i32 - 6)
}

fn pixels(img: &image::RgbImage, b: (i32, i32, i32, i32)) -> Vec<(i32, i32, [u8; 3])> {
    let mut v = Vec::new();
    for y in b.1..b.3 {
        for x in b.0..b.2 {
            v.push((x, y, img.get_pixel(x as u32, y as u32).0));
        }
    }
    v
}

#[test]
fn map_draws_absent_constant_stored_and_corrupt_bricks_as_their_marks() {
    let dir = tempfile::tempdir().unwrap();
    let vbk = layout_volume(dir.path());
    let png = dir.path().join("map.png");
    ok(&[
        "inspect",
        s(&vbk),
        "--map",
        s(&png),
        "--level",
        "0",
        "--by",
        "bytes",
    ]);
    let img = load_png(&png);
    let r = ContainerReader::open(&vbk).unwrap();
    let m = map::render(
        &r,
        &MapOptions {
            level: 0,
            by: Stat::Bytes,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(
        (img.width(), img.height()),
        (m.canvas.width, m.canvas.height)
    );
    // aspect of the frame is the volume's (unit spacing): 96 : 64
    let (fw, fh) = (m.frame[2] - m.frame[0], m.frame[3] - m.frame[1]);
    assert!((fw as f64 / fh as f64 - 1.5).abs() < 0.01, "{fw}×{fh}");
    assert_eq!(m.source_level, 0);
    assert!(m.verified);
    // stored, constant, absent, corrupt among the 24 shown bricks
    assert_eq!(m.counts, [12, 4, 8, 0]);
    for j in 0..4 {
        for i in 0..6 {
            let px = pixels(&img, brick_box(m.frame, i, j));
            let mut colours: Vec<[u8; 3]> = px.iter().map(|p| p.2).collect();
            colours.sort();
            colours.dedup();
            match i {
                0 | 1 => {
                    // absent: a checkerboard of exactly the two greys
                    assert_eq!(colours, vec![[58, 58, 58], [88, 88, 88]], "brick {i},{j}");
                }
                3 => {
                    // constant: a tinted (not grey) base with light hatching on x+y ≡ 0 (mod 7)
                    assert_eq!(colours.len(), 2, "brick {i},{j}: {colours:?}");
                    for &(x, y, c) in &px {
                        let on_hatch = (x + y).rem_euclid(7) == 0;
                        let light = c.iter().map(|&v| v as u32).sum::<u32>()
                            > colours
                                .iter()
                                .map(|c| c.iter().map(|&v| v as u32).sum::<u32>())
                                .min()
                                .unwrap();
                        assert_eq!(on_hatch, light, "brick {i},{j} pixel {x},{y}");
                    }
                    let base = px
                        .iter()
                        .find(|p| (p.0 + p.1).rem_euclid(7) != 0)
                        .unwrap()
                        .2;
                    assert!(
                        base[0] != base[1] || base[1] != base[2],
                        "untinted {base:?}"
                    );
                }
                _ => {
                    // stored: the noise shows through the tint (many colours), no checker greys
                    assert!(
                        colours.len() > 40,
                        "brick {i},{j}: {} colours",
                        colours.len()
                    );
                    assert!(!colours.contains(&[58, 58, 58]) && !colours.contains(&[88, 88, 88]));
                    assert!(!colours.contains(&map::CORRUPT));
                }
            }
        }
    }
    // Grid lines at brick edges: the column between bricks 2 and 3 is drawn in the grid colour.
    let x_edge = m.frame[0] + ((fw as f64) * 48.0 / 96.0).round() as i32;
    let mid_y = (m.frame[1] + m.frame[3]) / 2 + 3;
    assert_eq!(img.get_pixel(x_edge as u32, mid_y as u32).0, map::GRID);

    // Corrupt one payload byte of stored brick (4, 1, 0): with --verify it is drawn magenta with
    // a black cross, the command names it and exits 1.
    let e = r.brick(0, [4, 1, 0]).unwrap().clone();
    drop(r);
    let mut bytes = std::fs::read(&vbk).unwrap();
    bytes[e.offset as usize + e.stored_len as usize / 2] ^= 0x5a;
    std::fs::write(&vbk, bytes).unwrap();
    let bad = dir.path().join("bad.png");
    let o = volbrick(&["inspect", s(&vbk), "--map", s(&bad), "--verify"]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("[4, 1, 0]") && err.contains("corrupt"),
        "{err}"
    );
    let img = load_png(&bad);
    let b = brick_box(m.frame, 4, 1);
    let px = pixels(&img, b);
    let magenta = px.iter().filter(|p| p.2 == map::CORRUPT).count();
    let black = px.iter().filter(|p| p.2 == [0, 0, 0]).count();
    assert_eq!(magenta + black, px.len(), "only magenta and the cross");
    assert!(black > 10 && magenta > px.len() / 2);
    // the cross runs corner to corner: the brick's centre is black
    let (cx, cy) = ((b.0 + b.2) / 2, (b.1 + b.3) / 2);
    let near_black = (-2..=2)
        .flat_map(|d| [(cx + d, cy), (cx, cy + d)])
        .any(|(x, y)| img.get_pixel(x as u32, y as u32).0 == [0, 0, 0]);
    assert!(near_black);
    // its neighbours are still stored bricks
    let px = pixels(&img, brick_box(m.frame, 5, 1));
    assert!(!px.iter().any(|p| p.2 == map::CORRUPT));
    // the page finds it too: written, the brick named, exit 1
    let page = dir.path().join("bad.html");
    let o = volbrick(&["inspect", s(&vbk), "--html", s(&page)]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("level 0 brick [4, 1, 0]"));
    assert!(std::fs::read_to_string(&page)
        .unwrap()
        .contains("1 corrupt"));
}

#[test]
fn map_json_and_outputs_follow_the_contract() {
    let dir = tempfile::tempdir().unwrap();
    let vbk = layout_volume(dir.path());
    let j: serde_json::Value =
        serde_json::from_str(&ok(&["inspect", s(&vbk), "--json", "--bricks"])).unwrap();
    let l0 = &j["levels"][0];
    assert_eq!(l0["logical_bytes"], (NX * NY * NZ) as u64);
    assert_eq!(l0["absent_bricks"], 8);
    assert_eq!(l0["constant_bricks"], 12); // the old key counts absent + constant
    assert_eq!(l0["payload_bricks"], 12);
    // raw bytes count ghosts, logical bytes do not: 24 bricks of 20³ vs 96·64·16
    assert_eq!(l0["raw_bytes"], 24 * 20 * 20 * 20);
    let list = l0["brick_list"].as_array().unwrap();
    let b30 = list
        .iter()
        .find(|b| b["grid"] == serde_json::json!([3, 0, 0]))
        .unwrap();
    assert_eq!(b30["class"], "constant");
    assert_eq!(b30["logical_bytes"], 16 * 16 * 16);
    let b00 = list
        .iter()
        .find(|b| b["grid"] == serde_json::json!([0, 0, 0]))
        .unwrap();
    assert_eq!(b00["class"], "absent");
    assert!(j["stop_reason"]
        .as_str()
        .unwrap()
        .contains("fit in one brick"));

    // outputs: no overwrite without --force, nothing left beside them, usage errors exit 2
    let png = dir.path().join("m.png");
    ok(&["inspect", s(&vbk), "--map", s(&png)]);
    let first = std::fs::read(&png).unwrap();
    let o = volbrick(&["inspect", s(&vbk), "--map", s(&png), "--by", "ratio"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--force"));
    assert_eq!(std::fs::read(&png).unwrap(), first);
    ok(&[
        "inspect",
        s(&vbk),
        "--map",
        s(&png),
        "--by",
        "ratio",
        "--force",
    ]);
    assert_ne!(std::fs::read(&png).unwrap(), first);
    // deterministic: the same picture twice is the same bytes
    let again = dir.path().join("m2.png");
    ok(&["inspect", s(&vbk), "--map", s(&again), "--by", "ratio"]);
    assert_eq!(std::fs::read(&png).unwrap(), std::fs::read(&again).unwrap());
    for bad in [
        vec!["--map", "x.png", "--slice", "16"],
        vec!["--map", "x.png", "--level", "9"],
        vec!["--slice", "1"],
        vec!["--map", "x.png", "--by", "colour"],
        vec!["--map", "x.png", "--html", "x.png"],
    ] {
        let mut args = vec!["inspect", s(&vbk)];
        args.extend(bad.iter());
        let o = volbrick(&args);
        assert_eq!(
            o.status.code(),
            Some(2),
            "{bad:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
    let left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.') || n == "x.png")
        .collect();
    assert!(left.is_empty(), "{left:?}");
    // every axis and statistic draws
    for axis in ["x", "y", "z"] {
        for by in ["bytes", "ratio", "min", "max", "range", "constant", "flags"] {
            let p = dir.path().join(format!("{axis}-{by}.png"));
            ok(&[
                "inspect",
                s(&vbk),
                "--map",
                s(&p),
                "--axis",
                axis,
                "--by",
                by,
                "--level",
                "1",
            ]);
            assert!(load_png(&p).width() > 300);
        }
    }
}

/// The histogram picture of a u8 volume with half its voxels 40, a quarter 120 and a quarter
/// 200: its bars stand at those values on the labelled axis, with heights 2 : 1 : 1.
#[test]
fn histogram_peaks_stand_at_the_labelled_values() {
    let dir = tempfile::tempdir().unwrap();
    let n = 64 * 64 * 16;
    let v: Vec<u8> = (0..n)
        .map(|i| match (i / 64) % 64 {
            0..32 => 40,
            32..48 => 120,
            _ => 200,
        })
        .collect();
    let raw = dir.path().join("h.raw");
    std::fs::write(&raw, v).unwrap();
    let vbk = dir.path().join("h.vbk");
    ok(&[
        "convert",
        s(&raw),
        "--dims",
        "64,64,16",
        "--type",
        "u8",
        "--no-fsync",
        "-q",
        "-o",
        s(&vbk),
    ]);
    let png = dir.path().join("h.png");
    ok(&["inspect", s(&vbk), "--histogram", s(&png)]);
    let img = load_png(&png);
    let r = ContainerReader::open(&vbk).unwrap();
    let hist = &r.header().histogram;
    let out = histogram::render(&r);
    assert_eq!(
        (img.width(), img.height()),
        (out.canvas.width, out.canvas.height)
    );
    let ink = [30, 30, 30];
    for (panel, plot) in out.plots[..2].iter().enumerate() {
        let [x0, y0, x1, y1] = plot.frame;
        // the value at pixel x, from the frame and the stored histogram's range alone
        let span = hist.range[1] - hist.range[0];
        let x_of = |v: f64| x0 as f64 + (v - hist.range[0]) / span * (x1 - x0) as f64;
        let bar_height = |x: i32| {
            (y0..y1)
                .filter(|&y| {
                    let c = img.get_pixel(x as u32, y as u32).0;
                    c[2] as i32 > c[0] as i32 + 40 // the bars' blue
                })
                .count() as i32
        };
        let heights: Vec<i32> = (x0..x1).map(bar_height).collect();
        let tallest = heights.iter().copied().max().unwrap();
        // each value's bin centre is where its bar stands
        for (value, share) in [(40.0, 2), (120.0, 1), (200.0, 1)] {
            let x = x_of(value + 0.5).round() as i32;
            let h = (x - 2..=x + 2).map(bar_height).max().unwrap();
            if panel == 0 {
                let want = tallest * share / 2;
                assert!(
                    (h - want).abs() <= 1,
                    "panel {panel} value {value}: {h} vs {want}"
                );
            } else {
                assert!(h > tallest / 2, "log panel value {value}: {h}");
            }
        }
        // nothing stands between the peaks
        for v in [60.0, 90.0, 160.0, 185.0] {
            let x = x_of(v).round() as i32;
            assert_eq!(bar_height(x), 0, "panel {panel}: a bar at {v}");
        }
        // the axis is labelled at round values where the mapping puts them: a tick at 200
        // just under the 200 bar, and at 100 (ticks are 1, 2 or 5 × 10^k apart)
        for t in [100.0, 200.0] {
            let x = x_of(t).round() as i32;
            let tick = (x - 1..=x + 1).any(|x| img.get_pixel(x as u32, (y1 + 3) as u32).0 == ink);
            assert!(tick, "panel {panel}: no tick at {t}");
        }
    }
    // 2D: the flat regions put their voxels in the lowest gradient row at their values
    let p2 = out.plots[2];
    for v in [40.5, 120.5, 200.5] {
        let x = p2.x_of(v).round() as u32;
        let c = img.get_pixel(x, (p2.frame[3] - 1) as u32).0;
        assert_ne!(c, [255, 255, 255], "2D: empty cell at {v}");
    }
}

#[test]
fn html_page_is_self_contained_and_bounded() {
    let dir = tempfile::tempdir().unwrap();
    let vbk = layout_volume(dir.path());
    let html = dir.path().join("p.html");
    ok(&["inspect", s(&vbk), "--html", s(&html)]);
    let text = std::fs::read_to_string(&html).unwrap();
    assert!(
        !text.contains("http://") && !text.contains("https://"),
        "network reference"
    );
    // every image inline
    let srcs: Vec<&str> = text
        .split("src=\"")
        .skip(1)
        .map(|t| &t[..t.find('"').unwrap()])
        .collect();
    assert!(srcs.len() >= 8);
    assert!(srcs.iter().all(|s| s.starts_with("data:image/png;base64,")));
    assert!(text.contains("id=\"stop-reason\""));
    assert!(text.contains("slider-0") && text.contains("slider-1"));
    // the brick table: capped with a note when asked for fewer rows
    let r = ContainerReader::open(&vbk).unwrap();
    let page = volbrick::inspect::html::page(
        &r,
        &volbrick::inspect::html::PageOptions {
            max_rows: 5,
            ..Default::default()
        },
    )
    .unwrap();
    let total: u64 = r
        .header()
        .plan
        .levels()
        .iter()
        .map(|l| l.brick_count())
        .sum();
    assert_eq!(page.rows, (5, total as usize));
    assert!(page
        .html
        .contains(&format!("the first 5 of {total} bricks")));
    // a level's maps are one per brick layer along the axis (level 0 has one z layer; along x six)
    let px = volbrick::inspect::html::page_slices(&r, 0, volbrick::inspect::Axis::X);
    assert_eq!(px, vec![8, 24, 40, 56, 72, 88]);
}
