//! The self-contained inspect page: header, level table (with why the pyramid stopped), a
//! thumbnail of the coarsest level, the brick map of every level with a slider over its brick
//! layers, both histograms, and the brick table (sortable, searchable by grid index, paged).
//! Images are inline `data:` PNGs, styles and scripts inline: the page needs no network.
use super::map::{self, MapOptions};
use super::raster::{self, fmt_bytes, fmt_num, Canvas};
use super::{brick_logical_bytes, grid_of, level_bytes, stop_explanation, Axis, BrickClass};
use super::{InspectError, Stat};
use crate::container::{BrickStore, ContainerReader, FLAG_HAS_INF, FLAG_HAS_NAN};
use base64::Engine;
use serde_json::json;

/// Most brick rows the page carries (the rest are counted in a note; `--bricks --json` has all).
pub const MAX_BRICK_ROWS: usize = 20_000;
/// Most map slices per level (brick layers beyond are sampled evenly).
pub const MAX_SLICES_PER_LEVEL: usize = 16;

/// What the page shows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PageOptions {
    /// Axis of the maps.
    pub axis: Axis,
    /// Statistic the maps tint bricks by.
    pub by: Stat,
    /// Check the shown bricks' checksums on every map.
    pub verify: bool,
    /// Most brick rows carried (at most [`MAX_BRICK_ROWS`]).
    pub max_rows: usize,
}

impl Default for PageOptions {
    fn default() -> Self {
        PageOptions {
            axis: Axis::Z,
            by: Stat::Bytes,
            verify: false,
            max_rows: MAX_BRICK_ROWS,
        }
    }
}

/// The page, with counts for the caller's summary.
#[derive(Debug, Clone)]
pub struct Page {
    /// The HTML text.
    pub html: String,
    /// Map images embedded.
    pub maps: usize,
    /// Brick rows embedded, and bricks in the container.
    pub rows: (usize, usize),
    /// Corrupt bricks found on the maps: (level, grid, what failed).
    pub corrupt: Vec<(usize, [u32; 3], String)>,
}

/// `data:` URI of a PNG of `c`.
pub fn data_uri(c: &Canvas) -> String {
    format!(
        "data:image/png;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(c.png())
    )
}

/// Escapes text for HTML.
pub fn esc(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for ch in s.chars() {
        match ch {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&#39;"),
            _ => o.push(ch),
        }
    }
    o
}

/// JSON text safe inside a `<script>` element.
fn script_json(v: &serde_json::Value) -> String {
    v.to_string()
        .replace('<', "\\u003c")
        .replace('>', "\\u003e")
        .replace('&', "\\u0026")
}

/// The slices the page maps for a level: the middle of each brick layer along the axis,
/// at most [`MAX_SLICES_PER_LEVEL`] of them.
pub fn page_slices(r: &ContainerReader, level: usize, axis: Axis) -> Vec<u64> {
    let h = r.header();
    let lv = &h.plan.levels()[level];
    let a = axis.index();
    let b = h.plan.layout().edge();
    let layers = lv.brick_grid[a] as u64;
    let pick: Vec<u64> = if layers as usize <= MAX_SLICES_PER_LEVEL {
        (0..layers).collect()
    } else {
        let n = MAX_SLICES_PER_LEVEL as u64;
        (0..n)
            .map(|k| (k * (layers - 1) + (n - 1) / 2) / (n - 1))
            .collect()
    };
    let mut out: Vec<u64> = pick
        .into_iter()
        .map(|k| {
            let start = k * b;
            start + (lv.dims[a] - start).min(b) / 2
        })
        .collect();
    out.dedup();
    out
}

fn vec3<T: std::fmt::Display>(v: &[T]) -> String {
    v.iter()
        .map(|x| x.to_string())
        .collect::<Vec<_>>()
        .join(" × ")
}

fn stat_css_legend(by: Stat, range: [f64; 2]) -> String {
    if by.categorical() {
        let mut s = String::from("<div class=\"cats\">");
        for (name, c) in by.categories() {
            s.push_str(&format!(
                "<span><i style=\"background:rgb({},{},{})\"></i>{}</span>",
                c[0],
                c[1],
                c[2],
                esc(name)
            ));
        }
        s.push_str("</div>");
        return s;
    }
    let stops: Vec<String> = (0..=8)
        .map(|k| {
            let c = raster::ramp(k as f64 / 8.0);
            format!("rgb({},{},{})", c[0], c[1], c[2])
        })
        .collect();
    let lab = |v: f64| match by {
        Stat::Bytes => fmt_bytes(v.max(0.0) as u64),
        Stat::Ratio => format!("{}×", fmt_num((v * 100.0).round() / 100.0)),
        _ => fmt_num(v),
    };
    format!(
        "<div class=\"ramp\"><span>{}</span><b style=\"background:linear-gradient(to right,{})\"></b><span>{}</span></div>",
        esc(&lab(range[0])),
        stops.join(","),
        esc(&lab(range[1]))
    )
}

/// Builds the page.
pub fn page(r: &ContainerReader, opts: &PageOptions) -> Result<Page, InspectError> {
    let h = r.header();
    let name = r
        .path()
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mut o = String::with_capacity(1 << 20);
    o.push_str("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n");
    o.push_str(&format!(
        "<title>volbrick inspect: {}</title>\n<style>{}</style>\n</head>\n<body>\n",
        esc(&name),
        CSS
    ));
    o.push_str(&format!(
        "<header><h1>{}</h1><p>{} × {} × {} {} · {} levels · {} · {}</p></header>\n",
        esc(&name),
        h.dims[0],
        h.dims[1],
        h.dims[2],
        h.voxel_type.name(),
        h.plan.levels().len(),
        esc(&h.codec.name()),
        fmt_bytes(r.file_len())
    ));
    o.push_str("<nav><a href=\"#header\">Header</a><a href=\"#levels\">Levels</a><a href=\"#maps\">Brick maps</a><a href=\"#histograms\">Histograms</a><a href=\"#bricks\">Bricks</a></nav>\n<main>\n");

    // Header and thumbnail.
    let thumbnail = map::thumbnail(r, 256)?;
    let (thumb, thumb_level) = (&thumbnail.canvas, thumbnail.level);
    let mut corrupt: Vec<(usize, [u32; 3], String)> = Vec::new();
    fn note(l: usize, g: [u32; 3], why: &str, corrupt: &mut Vec<(usize, [u32; 3], String)>) {
        if !corrupt.iter().any(|(cl, cg, _)| *cl == l && *cg == g) {
            corrupt.push((l, g, why.to_string()));
        }
    }
    for (g, why) in &thumbnail.corrupt {
        note(thumb_level, *g, why, &mut corrupt);
    }
    let prov = &h.metadata["provenance"];
    let mut rows: Vec<(String, String)> = vec![
        ("file".into(), r.path().display().to_string()),
        (
            "file size".into(),
            format!("{} ({} bytes)", fmt_bytes(r.file_len()), r.file_len()),
        ),
        (
            "format".into(),
            format!("volbrick container {}.{}", h.format_major, h.format_minor),
        ),
        ("dims".into(), vec3(&h.dims)),
        (
            "voxel type".into(),
            format!("{} × {} component(s)", h.voxel_type.name(), h.components),
        ),
        ("spacing".into(), vec3(&h.spacing)),
        ("origin (LPS)".into(), vec3(&h.origin)),
        (
            "direction".into(),
            h.direction
                .chunks(3)
                .map(|c| {
                    format!(
                        "[{}]",
                        vec3(&c.iter().map(|&v| fmt_num(v)).collect::<Vec<_>>())
                            .replace(" × ", ", ")
                    )
                })
                .collect::<Vec<_>>()
                .join(" "),
        ),
        (
            "value range".into(),
            format!(
                "{} .. {}",
                fmt_num(h.value_range[0]),
                fmt_num(h.value_range[1])
            ),
        ),
        (
            "component ranges".into(),
            r.component_ranges()
                .iter()
                .enumerate()
                .map(|(k, c)| format!("{k}: {} .. {}", fmt_num(c[0]), fmt_num(c[1])))
                .collect::<Vec<_>>()
                .join("; "),
        ),
        (
            "bricks".into(),
            format!(
                "{}³ core + {} ghost voxels per side",
                h.plan.layout().brick_size().get(),
                h.plan.layout().ghost()
            ),
        ),
        (
            "codec".into(),
            format!(
                "{}{}",
                h.codec.name(),
                if h.shuffle { " (byte-shuffled)" } else { "" }
            ),
        ),
        (
            "filter / halving".into(),
            format!("{} / {}", h.plan.filter().name(), h.plan.halving().name()),
        ),
        ("checksum".into(), "xxh3-64 of stored bytes".into()),
    ];
    if let Some(obj) = prov.as_object() {
        for (k, v) in obj {
            let text = match v {
                serde_json::Value::String(s) => s.clone(),
                other => other.to_string(),
            };
            rows.push((format!("provenance.{k}"), text));
        }
    }
    o.push_str("<section id=\"header\"><h2>Header</h2><div class=\"row\"><table class=\"kv\">");
    for (k, v) in &rows {
        o.push_str(&format!("<tr><th>{}</th><td>{}</td></tr>", esc(k), esc(v)));
    }
    o.push_str(&format!(
        "</table><figure><img id=\"thumbnail\" alt=\"thumbnail\" src=\"{}\"><figcaption>level {thumb_level} (the coarsest with {} voxels across), middle z slice</figcaption></figure></div></section>\n",
        data_uri(thumb),
        map::THUMB_MIN_VOXELS
    ));

    // Levels.
    o.push_str("<section id=\"levels\"><h2>Levels</h2><table class=\"grid\"><thead><tr><th>level</th><th>dims</th><th>spacing</th><th>brick grid</th><th>bricks</th><th>stored</th><th>constant</th><th>absent</th><th>logical bytes</th><th>raw (with ghosts)</th><th>stored bytes</th><th>on disk (padded)</th><th>logical / stored</th></tr></thead><tbody>");
    for (l, lv) in h.plan.levels().iter().enumerate() {
        let b = level_bytes(r, l);
        o.push_str(&format!(
            "<tr><td>{l}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            vec3(&lv.dims),
            vec3(&lv.spacing.map(fmt_num)),
            vec3(&lv.brick_grid),
            lv.brick_count(),
            b.stored_bricks,
            b.constant,
            b.absent,
            fmt_bytes(b.logical),
            fmt_bytes(b.raw),
            fmt_bytes(b.stored),
            fmt_bytes(b.on_disk),
            if b.stored == 0 { "no payload".to_string() } else { format!("{:.2}×", b.ratio()) },
        ));
    }
    o.push_str(&format!(
        "</tbody></table><p class=\"stop\" id=\"stop-reason\">Why it stops: {}.</p><p class=\"note\">Logical bytes count each core voxel once; raw bytes are the decoded bricks with their ghost layers; stored bytes are the payloads after the codec; on disk adds the 4 KiB alignment of each payload. The ratio is logical / stored, so ghosts never inflate it.</p></section>\n",
        esc(&stop_explanation(r))
    ));

    // Maps.
    let swatches: Vec<String> = BrickClass::ALL
        .iter()
        .map(|&c| {
            let mut cv = Canvas::new(30, 20, raster::BACKGROUND);
            map::swatch(&mut cv, c, raster::ramp(0.6), 0, 0, 30, 20);
            data_uri(&cv)
        })
        .collect();
    let desc = [
        "stored: a payload in the file, tinted by the statistic",
        "constant: one value kept in the index, no payload (hatched)",
        "absent: uniform at the volume minimum (background), no payload (checkerboard)",
        "corrupt: its checksum or decoding failed when read (magenta, crossed)",
    ];
    o.push_str(&format!(
        "<section id=\"maps\"><h2>Brick maps <small>(axis {}, tinted by {})</small></h2><div class=\"marks\">",
        opts.axis.name(),
        esc(opts.by.title())
    ));
    for (k, s) in swatches.iter().enumerate() {
        o.push_str(&format!(
            "<span><img alt=\"{}\" src=\"{s}\">{}</span>",
            BrickClass::ALL[k].name(),
            esc(desc[k])
        ));
    }
    o.push_str("</div><p class=\"note\">Each map shows the middle slice of one brick layer; the slider steps through the layers. Grid lines are brick boundaries; numbers along the edges are brick indices; the bar under each map is a scale in world units.</p>");
    let mut nmaps = 0;
    for l in 0..h.plan.levels().len() {
        let slices = page_slices(r, l, opts.axis);
        let mut items = Vec::new();
        let mut corrupt_total = 0;
        let mut range = [0.0, 1.0];
        let mut verified = true;
        for &s in &slices {
            let m = map::render(
                r,
                &MapOptions {
                    level: l,
                    axis: opts.axis,
                    slice: Some(s),
                    by: opts.by,
                    verify: opts.verify,
                    max_px: map::PAGE_MAP_PX,
                    legend: false,
                },
            )?;
            corrupt_total += m.corrupt.len();
            for (g, why) in &m.corrupt {
                note(l, *g, why, &mut corrupt);
            }
            for (g, why) in &m.background_corrupt {
                note(m.source_level, *g, why, &mut corrupt);
            }
            range = m.stat_range;
            verified &= m.verified;
            items.push(json!({
                "slice": s,
                "src": data_uri(&m.canvas),
                "counts": m.counts,
                "source_level": m.source_level,
            }));
            nmaps += 1;
        }
        let mid = items.len() / 2;
        let first_src = items[mid]["src"].as_str().unwrap_or("").to_string();
        let lv = &h.plan.levels()[l];
        o.push_str(&format!(
            "<div class=\"level-map\" data-level=\"{l}\"><h3>Level {l} <small>{} voxels, {} bricks</small></h3>{}<div class=\"ctl\"><input type=\"range\" class=\"slider\" id=\"slider-{l}\" min=\"0\" max=\"{}\" value=\"{mid}\" aria-label=\"slice of level {l}\"><span class=\"slice-label\" id=\"label-{l}\"></span></div><img class=\"map\" id=\"map-{l}\" alt=\"brick map of level {l}\" src=\"{first_src}\"><p class=\"note\">{}{}</p><script type=\"application/json\" id=\"slices-{l}\">{}</script></div>",
            vec3(&lv.dims),
            vec3(&lv.brick_grid),
            stat_css_legend(opts.by, range),
            items.len() - 1,
            if verified { "checksums of the shown bricks checked" } else { "checksums of the shown bricks not checked (background from a coarser level; use --verify)" },
            if corrupt_total > 0 { format!("; {corrupt_total} corrupt") } else { String::new() },
            script_json(&json!(items)),
        ));
    }
    o.push_str("</section>\n");

    // Histograms.
    let (h1, _) = super::histogram::hist1d_panel(r, false);
    let (h1l, _) = super::histogram::hist1d_panel(r, true);
    let (h2, _) = super::histogram::hist2d_panel(r);
    o.push_str(&format!(
        "<section id=\"histograms\"><h2>Histograms <small>(level 0, finite values)</small></h2><img alt=\"histogram, linear\" src=\"{}\"><img alt=\"histogram, logarithmic\" src=\"{}\"><img alt=\"value by gradient magnitude\" src=\"{}\"></section>\n",
        data_uri(&h1),
        data_uri(&h1l),
        data_uri(&h2)
    ));

    // Bricks.
    let c = h.components as usize;
    let bg = h.value_range[0];
    let total: usize = h
        .plan
        .levels()
        .iter()
        .map(|lv| lv.brick_count() as usize)
        .sum();
    let mut data = Vec::new();
    'outer: for (l, lv) in h.plan.levels().iter().enumerate() {
        for (i, e) in r.level_entries(l).iter().enumerate() {
            if data.len() >= opts.max_rows.min(MAX_BRICK_ROWS) {
                break 'outer;
            }
            let g = grid_of(i, lv.brick_grid);
            let logical = brick_logical_bytes(r, l, g);
            let mut flags = Vec::new();
            if e.flags & FLAG_HAS_NAN != 0 {
                flags.push("nan");
            }
            if e.flags & FLAG_HAS_INF != 0 {
                flags.push("inf");
            }
            let num = |v: f64| if v.is_finite() { json!(v) } else { json!(null) };
            data.push(json!([
                l,
                g,
                BrickClass::of(e, bg).name(),
                e.codec_name(),
                e.stored_len,
                logical,
                e.raw_len,
                if e.stored_len > 0 {
                    num(logical as f64 / e.stored_len as f64)
                } else {
                    json!(null)
                },
                num(e.min[..c].iter().copied().fold(f64::INFINITY, f64::min)),
                num(e.max[..c].iter().copied().fold(f64::NEG_INFINITY, f64::max)),
                flags.join(","),
                e.offset,
            ]));
        }
    }
    let shown = data.len();
    o.push_str("<section id=\"bricks\"><h2>Bricks</h2><div class=\"ctl\"><label>grid index <input id=\"brick-search\" placeholder=\"i,j,k (e.g. 2,*,0)\"></label> <label>level <select id=\"brick-level\"><option value=\"\">all</option>");
    for l in 0..h.plan.levels().len() {
        o.push_str(&format!("<option value=\"{l}\">{l}</option>"));
    }
    o.push_str("</select></label> <span id=\"brick-count\"></span> <button id=\"prev\">&lt; prev</button> <button id=\"next\">next &gt;</button></div>");
    if shown < total {
        o.push_str(&format!(
            "<p class=\"note\" id=\"brick-cap\">The page lists the first {shown} of {total} bricks; <code>volbrick inspect FILE --bricks --json</code> lists all.</p>"
        ));
    }
    o.push_str("<table class=\"grid\" id=\"brick-table\"><thead><tr>");
    for (k, col) in [
        "level", "grid", "class", "codec", "stored", "logical", "raw", "ratio", "min", "max",
        "flags", "offset",
    ]
    .iter()
    .enumerate()
    {
        o.push_str(&format!("<th data-col=\"{k}\">{col}</th>"));
    }
    o.push_str(&format!(
        "</tr></thead><tbody></tbody></table><script type=\"application/json\" id=\"brick-data\">{}</script></section>\n</main>\n<script>{}</script>\n</body>\n</html>\n",
        script_json(&json!(data)),
        JS
    ));
    Ok(Page {
        html: o,
        maps: nmaps,
        rows: (shown, total),
        corrupt,
    })
}

const CSS: &str = r#"
body{font:14px/1.4 system-ui,sans-serif;margin:0;color:#1e1e1e;background:#fafafa}
header{background:#22313f;color:#fff;padding:12px 24px}header h1{margin:0;font-size:22px}header p{margin:4px 0 0;opacity:.85}
nav{padding:6px 24px;background:#e8ecef}nav a{margin-right:16px;color:#22313f}
main{padding:0 24px 40px}section{margin-top:22px}h2{border-bottom:1px solid #ccd;padding-bottom:4px}
h2 small,h3 small{font-weight:normal;color:#666}
table.kv th{text-align:left;padding:2px 12px 2px 0;color:#555;font-weight:normal;vertical-align:top}
table.kv td{font-family:ui-monospace,monospace}
table.grid{border-collapse:collapse;font-variant-numeric:tabular-nums}
table.grid th,table.grid td{border:1px solid #ccd;padding:3px 8px;text-align:right;white-space:nowrap}
table.grid th{background:#e8ecef;cursor:pointer;user-select:none}
table.grid th.asc::after{content:" \25B2"}table.grid th.desc::after{content:" \25BC"}
.row{display:flex;gap:32px;align-items:flex-start;flex-wrap:wrap}
figure{margin:0}figcaption{color:#666;font-size:12px}
.stop{font-weight:600}.note{color:#555;font-size:13px}
.marks span{display:inline-flex;align-items:center;gap:6px;margin:4px 18px 4px 0}
.level-map{display:inline-block;vertical-align:top;margin:0 24px 24px 0;padding:8px;background:#fff;border:1px solid #dde}
.level-map h3{margin:4px 0}
.ctl{margin:6px 0;display:flex;gap:10px;align-items:center;flex-wrap:wrap}.slider{width:260px}
.ramp{display:flex;align-items:center;gap:8px;font-size:12px}.ramp b{display:inline-block;width:200px;height:12px;border:1px solid #333}
.cats span{display:inline-flex;align-items:center;gap:4px;margin-right:12px;font-size:12px}.cats i{display:inline-block;width:14px;height:14px;border:1px solid #333}
#histograms img{display:block;margin:8px 0}
"#;

const JS: &str = r#"
(function(){
  document.querySelectorAll('.level-map').forEach(function(box){
    var l=box.dataset.level;
    var items=JSON.parse(document.getElementById('slices-'+l).textContent);
    var slider=document.getElementById('slider-'+l);
    var img=document.getElementById('map-'+l);
    var label=document.getElementById('label-'+l);
    function show(){
      var it=items[+slider.value];
      img.src=it.src;
      label.textContent='slice '+it.slice+' (layer '+(+slider.value+1)+' of '+items.length+')'+
        (it.source_level!=+l?' · background from level '+it.source_level:'');
    }
    slider.addEventListener('input',show);
    show();
  });
  var data=JSON.parse(document.getElementById('brick-data').textContent);
  var tbody=document.querySelector('#brick-table tbody');
  var search=document.getElementById('brick-search');
  var levelSel=document.getElementById('brick-level');
  var count=document.getElementById('brick-count');
  var page=0,per=100,sortCol=-1,sortDir=1,rows=data;
  function fmtBytes(n){if(n>=1073741824)return (n/1073741824).toFixed(2)+' GiB';if(n>=1048576)return (n/1048576).toFixed(1)+' MiB';if(n>=1024)return (n/1024).toFixed(1)+' KiB';return n+' B';}
  function cell(k,v){
    if(v===null)return '-';
    if(k===1)return v.join(',');
    if(k===4||k===5||k===6)return fmtBytes(v);
    if(k===7)return v.toFixed(2)+'\u00d7';
    return String(v);
  }
  function key(k,v){if(k===1)return v[2]*1e12+v[1]*1e6+v[0];if(v===null)return -Infinity;return v;}
  function matches(r){
    if(levelSel.value!==''&&r[0]!==+levelSel.value)return false;
    var q=search.value.trim();
    if(q==='')return true;
    var parts=q.split(/[\s,]+/).filter(function(p){return p!=='';});
    for(var i=0;i<parts.length&&i<3;i++){
      if(parts[i]==='*')continue;
      if(String(r[1][i])!==parts[i])return false;
    }
    return true;
  }
  function render(){
    rows=data.filter(matches);
    if(sortCol>=0){rows=rows.slice().sort(function(a,b){var x=key(sortCol,a[sortCol]),y=key(sortCol,b[sortCol]);return (x<y?-1:x>y?1:0)*sortDir;});}
    var pages=Math.max(1,Math.ceil(rows.length/per));
    if(page>=pages)page=pages-1;
    var html=[];
    rows.slice(page*per,(page+1)*per).forEach(function(r){
      html.push('<tr>'+r.map(function(v,k){return '<td>'+cell(k,v)+'</td>';}).join('')+'</tr>');
    });
    tbody.innerHTML=html.join('');
    count.textContent=rows.length+' bricks · page '+(page+1)+' of '+pages;
  }
  document.querySelectorAll('#brick-table th').forEach(function(th){
    th.addEventListener('click',function(){
      var k=+th.dataset.col;
      sortDir=(sortCol===k)?-sortDir:1;sortCol=k;
      document.querySelectorAll('#brick-table th').forEach(function(o){o.className='';});
      th.className=sortDir>0?'asc':'desc';
      page=0;render();
    });
  });
  search.addEventListener('input',function(){page=0;render();});
  levelSel.addEventListener('change',function(){page=0;render();});
  document.getElementById('prev').addEventListener('click',function(){if(page>0){page--;render();}});
  document.getElementById('next').addEventListener('click',function(){page++;render();});
  render();
})();
"#;
