//! volbrick's integration tests as one test binary (`cargo test --test suite MODULE::`): one
//! link instead of one per file. Each module is a file of this folder; `common` holds the
//! helpers they share. The S3 tests (s3_cli, s3_write, s3_faults) stay binaries of their own,
//! run against a real server by tests/s3/run.sh.

mod common;

mod bad_inputs_cli;
mod batch_cli;
mod cli_contract;
mod codec_io;
mod colour;
mod compare_cli;
mod compare_fixtures;
mod compare_flip;
mod container_conformance;
mod dicom_archive_cli;
mod dicom_scanner_cli;
mod doc_examples;
mod documented_behaviour;
mod extremes;
mod faults;
mod hardening;
mod histogram;
mod inspect_pictures;
mod integrity;
mod interrupt;
mod io_contract;
mod io_defects;
mod io_seams;
mod issue24_inputs;
mod module_cycles;
mod progressive;
mod pyramid_levels;
mod pyramid_props;
mod readers_cli;
mod regress;
mod regress_goldens;
mod render_e2e;
mod render_target;
mod roundtrip;
mod row_placement;
mod source_rules;
mod tf_files;
mod tradeoff;
mod wide_values;
mod window_greys;
mod zarr_codecs;
mod zarr_input;
