//! The three payload strategies on hand-made files whose expected voxels are computed here.
use flate2::write::GzEncoder;
use std::io::Write;
use std::path::{Path, PathBuf};
use volbrick_payload::{open_payload, Codec, DataFile, Payload, Selection, Skip};
use volbrick_source::conformance::check_source;
use volbrick_source::endian::Endian;
use volbrick_source::VolumeSource;
use volbrick_source::{Header, VoxelType};

const DIMS: [u64; 3] = [5, 4, 6];

fn values() -> Vec<u16> {
    (0..DIMS.iter().product::<u64>())
        .map(|i| (i as u16).wrapping_mul(2654).wrapping_add(7))
        .collect()
}

fn le(v: &[u16]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn be(v: &[u16]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_be_bytes()).collect()
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::File::create(&p).unwrap().write_all(bytes).unwrap();
    p
}

fn payload(
    dir: &Path,
    files: Vec<DataFile>,
    codec: Codec,
    endian: Endian,
    per_file: u64,
) -> Payload {
    Payload {
        header_path: dir.join("header.txt"),
        files,
        codec,
        endian,
        voxel_type: VoxelType::U16,
        bytes_per_file: per_file,
        file_field: "data file",
        skip_field: "byte skip",
        line_field: "line skip",
    }
}

fn file(path: PathBuf, start: u64, line_skip: u64, byte_skip: Skip) -> DataFile {
    DataFile {
        path,
        start,
        line_skip,
        byte_skip,
        compressed_len: None,
    }
}

#[test]
fn multi_file_raw_with_per_file_offsets_conforms() {
    let dir = tempfile::tempdir().unwrap();
    let v = values();
    let per = (DIMS[0] * DIMS[1] * 2) as usize * 2; // two slices per file
    let data = be(&v);
    let f0 = write(
        dir.path(),
        "a",
        &[b"line one\nline two\n".as_slice(), &data[..per]].concat(),
    );
    let f1 = write(
        dir.path(),
        "b",
        &[b"XYZ".as_slice(), &data[per..2 * per]].concat(),
    );
    let f2 = write(
        dir.path(),
        "c",
        &[b"junk-junk".as_slice(), &data[2 * per..]].concat(),
    );
    let files = vec![
        file(f0, 0, 2, Skip::Bytes(0)),
        file(f1, 0, 0, Skip::Bytes(3)),
        file(f2, 0, 0, Skip::FromEnd),
    ];
    let pl = payload(dir.path(), files, Codec::Raw, Endian::Big, per as u64);
    let open = || {
        let s = open_payload(
            Header::new(DIMS, VoxelType::U16, 1),
            pl.clone(),
            Selection::All,
            "t",
        )
        .unwrap();
        // read in any order, and every data file is named after the header
        assert!(s.is_random_access());
        assert_eq!(s.input_files().len(), 4);
        Box::new(s) as Box<dyn volbrick_source::VolumeSource>
    };
    check_source("multi-raw", open, &le(&v));
}

#[test]
fn gzip_files_with_decoded_byte_skip_and_an_offset_selection_conform() {
    let dir = tempfile::tempdir().unwrap();
    let v = values();
    // The payload holds two volumes; the second is selected. Each of two files carries one
    // volume behind 4 decoded junk bytes.
    let vol = le(&v);
    let mut files = Vec::new();
    for (i, name) in ["g0", "g1"].iter().enumerate() {
        let mut e = GzEncoder::new(Vec::new(), flate2::Compression::fast());
        e.write_all(b"skip").unwrap();
        let mut body = vol.clone();
        if i == 0 {
            body.iter_mut().for_each(|b| *b = !*b);
        }
        e.write_all(&body).unwrap();
        let p = write(
            dir.path(),
            name,
            &[b"HDR\n".as_slice(), &e.finish().unwrap()].concat(),
        );
        files.push(file(p, 0, 1, Skip::Bytes(4)));
    }
    let pl = payload(
        dir.path(),
        files,
        Codec::Gzip,
        Endian::Little,
        vol.len() as u64,
    );
    let open = || {
        Box::new(
            open_payload(
                Header::new(DIMS, VoxelType::U16, 1),
                pl.clone(),
                Selection::Offset(vol.len() as u64),
                "t",
            )
            .unwrap(),
        ) as Box<dyn volbrick_source::VolumeSource>
    };
    check_source("gzip-offset", open, &vol);
}

#[test]
fn strided_pick_from_text_conforms() {
    let dir = tempfile::tempdir().unwrap();
    let v = values();
    // Three interleaved "time steps" per voxel: t0 = v, t1 = v + 1, t2 = 0; pick t1.
    let mut text = String::new();
    for x in &v {
        text.push_str(&format!("{x} {} 0\n", x.wrapping_add(1)));
    }
    let p = write(dir.path(), "t.txt", text.as_bytes());
    let pl = payload(
        dir.path(),
        vec![file(p, 0, 0, Skip::Bytes(0))],
        Codec::Text,
        Endian::Big,
        v.len() as u64 * 6,
    );
    let sel = Selection::Strided {
        inner: 2,
        count: 3,
        pick: 1,
    };
    let want: Vec<u16> = v.iter().map(|x| x.wrapping_add(1)).collect();
    let open = || {
        Box::new(open_payload(Header::new(DIMS, VoxelType::U16, 1), pl.clone(), sel, "t").unwrap())
            as Box<dyn volbrick_source::VolumeSource>
    };
    check_source("text-strided", open, &le(&want));
}

#[test]
fn inconsistent_payloads_are_rejected_before_reading() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(dir.path(), "d", &[0u8; 240]);
    let h = || Header::new(DIMS, VoxelType::U16, 1);
    let pl = |codec, skip| {
        payload(
            dir.path(),
            vec![file(p.clone(), 0, 0, skip)],
            codec,
            Endian::Little,
            240,
        )
    };
    let e = open_payload(
        h(),
        pl(Codec::Raw, Skip::Bytes(0)),
        Selection::Offset(2),
        "t",
    )
    .unwrap_err();
    assert!(e.to_string().contains("outside"), "{e}");
    let e = open_payload(
        h(),
        pl(Codec::Raw, Skip::Bytes(0)),
        Selection::Strided {
            inner: 2,
            count: 2,
            pick: 0,
        },
        "t",
    )
    .unwrap_err();
    assert!(e.to_string().contains("cannot pick"), "{e}");
    let e = open_payload(h(), pl(Codec::Gzip, Skip::FromEnd), Selection::All, "t").unwrap_err();
    assert!(
        e.to_string().contains("byte skip") && e.to_string().contains("-1"),
        "{e}"
    );
    let e = open_payload(h(), pl(Codec::Raw, Skip::Bytes(1)), Selection::All, "t").unwrap_err();
    assert!(e.to_string().contains("truncated"), "{e}");
    let missing = payload(
        dir.path(),
        vec![file(dir.path().join("nope"), 0, 0, Skip::Bytes(0))],
        Codec::Gzip,
        Endian::Little,
        240,
    );
    let e = open_payload(h(), missing, Selection::All, "t")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("header.txt") && e.contains("data file") && e.contains("nope"),
        "{e}"
    );
    let e = open_payload(h(), pl(Codec::Raw, Skip::Bytes(0)), Selection::All, "t");
    assert!(e.is_ok());
    let lines = payload(
        dir.path(),
        vec![file(p.clone(), 0, 3, Skip::Bytes(0))],
        Codec::Raw,
        Endian::Little,
        240,
    );
    let e = open_payload(h(), lines, Selection::All, "t")
        .unwrap_err()
        .to_string();
    assert!(e.contains("line skip: 3"), "{e}");
}

/// A moderately compressible payload: Huffman-coded deflate blocks and real bzip2 blocks, so a
/// flip in the middle lands in coded data rather than in a stored block.
fn corruptible() -> Vec<u8> {
    (0..DIMS.iter().product::<u64>() * 2)
        .map(|i| ((i * 7) % 13 + (i / 17) % 5) as u8)
        .collect()
}

fn compress(codec: Codec, data: &[u8]) -> Vec<u8> {
    match codec {
        Codec::Gzip => {
            let mut e = GzEncoder::new(Vec::new(), flate2::Compression::default());
            e.write_all(data).unwrap();
            e.finish().unwrap()
        }
        Codec::Zlib => {
            let mut e = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::default());
            e.write_all(data).unwrap();
            e.finish().unwrap()
        }
        Codec::Bzip2 => {
            let mut e = bzip2::write::BzEncoder::new(Vec::new(), bzip2::Compression::default());
            e.write_all(data).unwrap();
            e.finish().unwrap()
        }
        _ => unreachable!("compressed codecs only"),
    }
}

/// Opens `stream` as a one-file payload of `DIMS` u16 voxels and reads every slab in order.
fn read_all(dir: &Path, codec: Codec, stream: &[u8], per_file: u64) -> Result<Vec<u8>, String> {
    let p = write(dir, "data", stream);
    let pl = payload(
        dir,
        vec![file(p, 0, 0, Skip::Bytes(0))],
        codec,
        Endian::Little,
        per_file,
    );
    let mut s = open_payload(
        Header::new(DIMS, VoxelType::U16, 1),
        pl,
        Selection::All,
        "t",
    )
    .map_err(|e| e.to_string())?;
    let slice = (DIMS[0] * DIMS[1] * 2) as usize;
    let mut out = vec![0u8; slice * DIMS[2] as usize];
    for z in 0..DIMS[2] {
        let b = &mut out[z as usize * slice..(z as usize + 1) * slice];
        volbrick_source::VolumeSource::read_slab(&mut s, z..z + 1, b).map_err(|e| e.to_string())?;
    }
    Ok(out)
}

/// Regression (hardening item 1): a corrupt gzip, zlib or bzip2 payload was converted into wrong
/// voxels with exit 0, because the reader stopped at the declared byte count and never read the
/// trailer. Every stream is now read to its end and its checksums verified; data after the end,
/// and streams too long or too short for the header, are errors naming the data file.
#[test]
fn corrupt_compressed_payloads_are_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let data = corruptible();
    let n = data.len() as u64;
    for codec in [Codec::Gzip, Codec::Zlib, Codec::Bzip2] {
        let good = compress(codec, &data);
        let name = codec.name();
        assert_eq!(
            read_all(dir.path(), codec, &good, n).unwrap(),
            data,
            "{name}"
        );
        let mut cases: Vec<(String, Vec<u8>)> = Vec::new();
        // Flips across the middle half of the stream.
        for k in 0..16 {
            let at = good.len() / 4 + k * good.len() / 32;
            let mut c = good.clone();
            c[at] ^= 0x5a;
            cases.push((format!("byte {at} of {} flipped", good.len()), c));
        }
        // The checksums at the end of each format.
        let trailer: &[(usize, &str)] = match codec {
            Codec::Gzip => &[
                (8, "CRC32"),
                (5, "CRC32 high byte"),
                (4, "ISIZE"),
                (1, "ISIZE high byte"),
            ],
            Codec::Zlib => &[(4, "Adler-32"), (1, "Adler-32 low byte")],
            _ => &[(2, "stream CRC"), (4, "stream CRC")],
        };
        for &(back, what) in trailer {
            let mut c = good.clone();
            let at = c.len() - back;
            c[at] ^= 0x01;
            cases.push((format!("{what} flipped"), c));
        }
        cases.push((
            "garbage after the stream".into(),
            [good.clone(), b"JUNK".to_vec()].concat(),
        ));
        cases.push((
            "zeros after the stream".into(),
            [good.clone(), vec![0; 16]].concat(),
        ));
        cases.push(("stream cut short".into(), good[..good.len() - 12].to_vec()));
        let longer = compress(codec, &[data.clone(), vec![1, 2, 3, 4]].concat());
        cases.push(("stream decodes to 4 bytes more".into(), longer));
        let shorter = compress(codec, &data[..data.len() - 2]);
        cases.push(("stream decodes to 2 bytes fewer".into(), shorter));
        for (what, bytes) in cases {
            match read_all(dir.path(), codec, &bytes, n) {
                Ok(v) => panic!("{name}, {what}: accepted (voxels equal: {})", v == data),
                Err(e) => assert!(
                    e.contains("data"),
                    "{name}, {what}: error does not name the file: {e}"
                ),
            }
        }
    }
}

/// Regression (hardening item 1): the checksum of a stream is checked even where the selected
/// volume ends before the stream does (one time step of a gzip file holding two), and in every
/// file of a multi-file payload.
#[test]
fn corrupt_streams_beyond_the_selected_volume_are_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let vol = le(&values());
    let two = [vol.clone(), vol.iter().map(|b| !b).collect()].concat();
    let mut stream = compress(Codec::Gzip, &two);
    let crc = stream.len() - 8;
    stream[crc] ^= 1;
    let p = write(dir.path(), "two", &stream);
    let pl = payload(
        dir.path(),
        vec![file(p, 0, 0, Skip::Bytes(0))],
        Codec::Gzip,
        Endian::Little,
        two.len() as u64,
    );
    let mut s = open_payload(
        Header::new(DIMS, VoxelType::U16, 1),
        pl,
        Selection::Offset(0),
        "t",
    )
    .unwrap();
    let mut buf = vec![0u8; vol.len()];
    let e = volbrick_source::VolumeSource::read_slab(&mut s, 0..DIMS[2], &mut buf).unwrap_err();
    assert!(e.to_string().contains("two"), "{e}");

    // Two files of one volume; the first one's trailer is corrupt.
    let half = vol.len() / 2;
    let mut a = compress(Codec::Gzip, &vol[..half]);
    let at = a.len() - 3;
    a[at] ^= 0x10;
    let pa = write(dir.path(), "part-a", &a);
    let pb = write(dir.path(), "part-b", &compress(Codec::Gzip, &vol[half..]));
    let pl = payload(
        dir.path(),
        vec![
            file(pa, 0, 0, Skip::Bytes(0)),
            file(pb, 0, 0, Skip::Bytes(0)),
        ],
        Codec::Gzip,
        Endian::Little,
        half as u64,
    );
    let mut s = open_payload(
        Header::new(DIMS, VoxelType::U16, 1),
        pl,
        Selection::All,
        "t",
    )
    .unwrap();
    let e = volbrick_source::VolumeSource::read_slab(&mut s, 0..DIMS[2], &mut buf).unwrap_err();
    assert!(e.to_string().contains("part-a"), "{e}");
}
