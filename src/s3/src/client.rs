//! One bucket's client: the synchronous face of an `object_store` S3 client.

use std::future::Future;
use std::ops::Range;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, OnceLock};

use bytes::{Bytes, BytesMut};
use futures_util::stream::{self, StreamExt, TryStreamExt};
use object_store::aws::{AmazonS3, AmazonS3Builder, AmazonS3ConfigKey};
use object_store::client::{HttpClient, HttpConnector, ReqwestConnector};
use object_store::path::Path;
use object_store::{
    BackoffConfig, ClientOptions, ObjectStore, ObjectStoreExt, PutMode, PutOptions, PutPayload,
    RetryConfig,
};

use crate::config::{Credentials, Settings};
use crate::ranges::{coalesce, IO_SIZE};
use crate::{S3Error, S3Options, S3Url};

/// The most entries one listing returns before it is refused as unbounded.
pub const MAX_LIST_ENTRIES: usize = 10_000_000;

/// What `HEAD` tells of an object.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ObjectInfo {
    /// Its size in bytes.
    pub size: u64,
    /// Its entity tag, when the server gave one.
    pub etag: Option<String>,
}

/// One object of a listing.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ListEntry {
    /// The full key.
    pub key: String,
    /// The size in bytes.
    pub size: u64,
    /// Its entity tag, when the server gave one.
    pub etag: Option<String>,
}

/// Counters of the requests this client sent (a retry is not counted again, and a listing
/// counts as one request however many pages it takes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct S3Stats {
    /// Requests sent.
    pub requests: u64,
    /// Payload bytes read (ranged and whole-object reads).
    pub bytes_read: u64,
    /// Payload bytes written (parts and whole objects).
    pub bytes_written: u64,
}

pub(crate) struct Inner {
    pub bucket: String,
    pub store: AmazonS3,
    pub http: HttpClient,
    pub settings: Settings,
    pub opts: S3Options,
    requests: AtomicU64,
    bytes_read: AtomicU64,
    bytes_written: AtomicU64,
}

impl Inner {
    pub fn url(&self, key: &str) -> String {
        format!("s3://{}/{}", self.bucket, key)
    }

    pub fn count(&self, requests: u64, read: u64, written: u64) {
        self.requests.fetch_add(requests, Ordering::Relaxed);
        self.bytes_read.fetch_add(read, Ordering::Relaxed);
        self.bytes_written.fetch_add(written, Ordering::Relaxed);
    }

    /// The object path of `key` (a folder's trailing `/` dropped).
    pub fn path(&self, key: &str) -> Result<Path, S3Error> {
        let body = key.strip_suffix('/').unwrap_or(key);
        Path::parse(body).map_err(|e| S3Error::InvalidUrl {
            url: self.url(key),
            reason: e.to_string(),
        })
    }

    pub async fn head(&self, key: &str) -> Result<ObjectInfo, S3Error> {
        let path = self.path(key)?;
        self.count(1, 0, 0);
        let meta = self
            .store
            .head(&path)
            .await
            .map_err(|e| S3Error::from_store(&self.url(key), "HEAD", e))?;
        Ok(ObjectInfo {
            size: meta.size,
            etag: meta.e_tag,
        })
    }

    /// One ranged GET, split into requests of at most [`IO_SIZE`] run one after another.
    pub async fn get_range(&self, key: &str, range: Range<u64>) -> Result<Bytes, S3Error> {
        let path = self.path(key)?;
        if range.start >= range.end {
            return Ok(Bytes::new());
        }
        let want = range.end - range.start;
        let mut pieces = Vec::new();
        let mut at = range.start;
        while at < range.end {
            let end = range.end.min(at + IO_SIZE);
            self.count(1, end - at, 0);
            let b = self
                .store
                .get_range(&path, at..end)
                .await
                .map_err(|e| S3Error::from_store(&self.url(key), "GET range", e))?;
            if b.len() as u64 != end - at {
                return Err(S3Error::Invalid {
                    url: self.url(key),
                    detail: format!(
                        "the range {at}..{end} gave {} bytes (the object is shorter or changed)",
                        b.len()
                    ),
                });
            }
            pieces.push(b);
            at = end;
        }
        if pieces.len() == 1 {
            return Ok(pieces.pop().unwrap_or_default());
        }
        let mut all = BytesMut::with_capacity(want as usize);
        for p in pieces {
            all.extend_from_slice(&p);
        }
        Ok(all.freeze())
    }
}

/// A client for one bucket. Cheap to clone; all clones share one connection pool.
#[derive(Clone)]
pub struct S3Client {
    pub(crate) inner: Arc<Inner>,
}

impl std::fmt::Debug for S3Client {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("S3Client")
            .field("bucket", &self.inner.bucket)
            .field("endpoint", &self.inner.settings.endpoint)
            .field("region", &self.inner.settings.region)
            .finish()
    }
}

fn runtime() -> Result<&'static tokio::runtime::Runtime, String> {
    static RT: OnceLock<Result<tokio::runtime::Runtime, String>> = OnceLock::new();
    RT.get_or_init(|| {
        tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .thread_name("volbrick-s3")
            .enable_all()
            .build()
            .map_err(|e| format!("cannot start the S3 I/O runtime: {e}"))
    })
    .as_ref()
    .map_err(|e| e.clone())
}

/// Runs `fut` on the crate's runtime and waits for it.
pub(crate) fn block_on<T>(
    url: &str,
    fut: impl Future<Output = Result<T, S3Error>>,
) -> Result<T, S3Error> {
    let rt = runtime().map_err(|reason| S3Error::Config {
        url: url.to_string(),
        reason,
    })?;
    rt.block_on(fut)
}

/// Spawns `fut` on the crate's runtime.
pub(crate) fn spawn<T: Send + 'static>(
    url: &str,
    fut: impl Future<Output = T> + Send + 'static,
) -> Result<tokio::task::JoinHandle<T>, S3Error> {
    let rt = runtime().map_err(|reason| S3Error::Config {
        url: url.to_string(),
        reason,
    })?;
    Ok(rt.spawn(fut))
}

/// The environment variables passed on to `object_store`'s credential providers.
const PROVIDER_VARS: [&str; 7] = [
    "AWS_WEB_IDENTITY_TOKEN_FILE",
    "AWS_ROLE_ARN",
    "AWS_ROLE_SESSION_NAME",
    "AWS_ENDPOINT_URL_STS",
    "AWS_CONTAINER_CREDENTIALS_RELATIVE_URI",
    "AWS_CONTAINER_CREDENTIALS_FULL_URI",
    "AWS_CONTAINER_AUTHORIZATION_TOKEN_FILE",
];

impl S3Client {
    /// A client for `url`'s bucket, configured from the process environment.
    pub fn connect(url: &S3Url, opts: &S3Options) -> Result<Self, S3Error> {
        Self::connect_with_env(url, opts, &|k| std::env::var(k).ok())
    }

    /// A client for `url`'s bucket, configured from the variables `env` looks up.
    pub fn connect_with_env(
        url: &S3Url,
        opts: &S3Options,
        env: &dyn Fn(&str) -> Option<String>,
    ) -> Result<Self, S3Error> {
        let shown = url.to_string();
        let settings = Settings::resolve(env, opts, &shown)?;
        let cfg_err = |e: object_store::Error| S3Error::Config {
            url: shown.clone(),
            reason: crate::error::chain(&e),
        };
        let client_options = ClientOptions::new()
            .with_allow_http(settings.allow_http)
            .with_connect_timeout(opts.connect_timeout)
            .with_read_timeout(opts.io_timeout)
            .with_timeout(opts.request_timeout);
        let retry = RetryConfig {
            backoff: BackoffConfig {
                init_backoff: std::time::Duration::from_millis(100),
                max_backoff: std::time::Duration::from_secs(2),
                base: 2.0,
            },
            max_retries: opts.max_retries,
            retry_timeout: opts.retry_timeout,
        };
        let mut b = AmazonS3Builder::new()
            .with_bucket_name(url.bucket())
            .with_region(settings.region.clone())
            .with_virtual_hosted_style_request(false)
            .with_client_options(client_options.clone())
            .with_retry(retry);
        if let Some(e) = &settings.endpoint {
            b = b.with_endpoint(e.clone());
        }
        match &settings.credentials {
            Credentials::Anonymous => b = b.with_skip_signature(true),
            Credentials::Static {
                key_id,
                secret,
                token,
            } => {
                b = b
                    .with_access_key_id(key_id.clone())
                    .with_secret_access_key(secret.clone());
                if let Some(t) = token {
                    b = b.with_token(t.clone());
                }
            }
            Credentials::Provider(_) => {
                for var in PROVIDER_VARS {
                    if let Some(v) = env(var).filter(|v| !v.is_empty()) {
                        let key: AmazonS3ConfigKey =
                            var.to_ascii_lowercase().parse().map_err(cfg_err)?;
                        b = b.with_config(key, v);
                    }
                }
                if let Some(m) = &settings.metadata_endpoint {
                    b = b.with_metadata_endpoint(m.clone());
                }
            }
        }
        let store = b.build().map_err(cfg_err)?;
        let http = ReqwestConnector::default()
            .connect(&client_options)
            .map_err(cfg_err)?;
        Ok(S3Client {
            inner: Arc::new(Inner {
                bucket: url.bucket().to_string(),
                store,
                http,
                settings,
                opts: opts.clone(),
                requests: AtomicU64::new(0),
                bytes_read: AtomicU64::new(0),
                bytes_written: AtomicU64::new(0),
            }),
        })
    }

    /// The bucket.
    pub fn bucket(&self) -> &str {
        &self.inner.bucket
    }

    /// The `s3://` URL of `key` in this bucket.
    pub fn url(&self, key: &str) -> String {
        self.inner.url(key)
    }

    /// The requests sent so far by this client and its clones.
    pub fn stats(&self) -> S3Stats {
        S3Stats {
            requests: self.inner.requests.load(Ordering::Relaxed),
            bytes_read: self.inner.bytes_read.load(Ordering::Relaxed),
            bytes_written: self.inner.bytes_written.load(Ordering::Relaxed),
        }
    }

    /// The size (and entity tag) of the object at `key`.
    pub fn head(&self, key: &str) -> Result<ObjectInfo, S3Error> {
        block_on(&self.url(key), self.inner.head(key))
    }

    /// Whether an object exists at `key`.
    pub fn exists(&self, key: &str) -> Result<bool, S3Error> {
        match self.head(key) {
            Ok(_) => Ok(true),
            Err(S3Error::NotFound { .. }) => Ok(false),
            Err(e) => Err(e),
        }
    }

    /// The bytes of `range` of the object at `key` (all of them, or an error).
    pub fn read_range(&self, key: &str, range: Range<u64>) -> Result<Bytes, S3Error> {
        block_on(&self.url(key), self.inner.get_range(key, range))
    }

    /// Fills `buf` with the bytes at `offset` of the object at `key`.
    pub fn read_at(&self, key: &str, offset: u64, buf: &mut [u8]) -> Result<(), S3Error> {
        let end = offset
            .checked_add(buf.len() as u64)
            .ok_or_else(|| S3Error::Invalid {
                url: self.url(key),
                detail: format!("the range at {offset} of {} bytes overflows", buf.len()),
            })?;
        let b = self.read_range(key, offset..end)?;
        buf.copy_from_slice(&b);
        Ok(())
    }

    /// The bytes of each of `ranges` of the object at `key`, in the order asked. Neighbouring
    /// ranges are coalesced into requests of at most [`IO_SIZE`] ([`crate::coalesce`]), and up to
    /// [`S3Options::concurrency`] requests run at once.
    pub fn read_ranges(&self, key: &str, ranges: &[Range<u64>]) -> Result<Vec<Bytes>, S3Error> {
        if let Some(r) = ranges.iter().find(|r| r.start > r.end) {
            return Err(S3Error::Invalid {
                url: self.url(key),
                detail: format!("the range {}..{} is reversed", r.start, r.end),
            });
        }
        let spans = coalesce(ranges, IO_SIZE);
        let inner = &self.inner;
        let fetched: Vec<Bytes> = block_on(&self.url(key), async {
            stream::iter(spans.iter().map(|s| inner.get_range(key, s.range.clone())))
                .buffered(inner.opts.concurrency.max(1))
                .try_collect()
                .await
        })?;
        let mut out = vec![Bytes::new(); ranges.len()];
        for (span, data) in spans.iter().zip(fetched) {
            for &m in &span.members {
                let r = &ranges[m];
                let a = (r.start - span.range.start) as usize;
                let b = (r.end - span.range.start) as usize;
                out[m] = data.slice(a..b);
            }
        }
        Ok(out)
    }

    /// The whole object at `key`, refused when it is larger than `max_bytes`.
    pub fn get(&self, key: &str, max_bytes: u64) -> Result<Bytes, S3Error> {
        let info = self.head(key)?;
        if info.size > max_bytes {
            return Err(S3Error::Invalid {
                url: self.url(key),
                detail: format!(
                    "the object has {} bytes, more than the limit of {max_bytes}",
                    info.size
                ),
            });
        }
        self.read_range(key, 0..info.size)
    }

    /// Every object under the folder `prefix` (a key ending in `/`, or empty for the whole
    /// bucket), at any depth, sorted by key. Pages of the listing are fetched one after another.
    pub fn list(&self, prefix: &str) -> Result<Vec<ListEntry>, S3Error> {
        let mut out = self.list_up_to(prefix, MAX_LIST_ENTRIES + 1)?;
        if out.len() > MAX_LIST_ENTRIES {
            return Err(S3Error::Invalid {
                url: self.url(prefix),
                detail: format!("more than {MAX_LIST_ENTRIES} objects under the prefix"),
            });
        }
        out.sort_by(|a, b| a.key.cmp(&b.key));
        Ok(out)
    }

    /// The first `limit` objects (in key order) under the folder `prefix`, at any depth: only
    /// the pages needed are fetched.
    pub fn list_first(&self, prefix: &str, limit: usize) -> Result<Vec<ListEntry>, S3Error> {
        self.list_up_to(prefix, limit)
    }

    /// At most `limit` objects under `prefix`, in the server's (key) order, fetching pages
    /// only until `limit` are found.
    fn list_up_to(&self, prefix: &str, limit: usize) -> Result<Vec<ListEntry>, S3Error> {
        let url = self.url(prefix);
        let inner = &self.inner;
        let path = if prefix.is_empty() {
            None
        } else {
            Some(inner.path(prefix)?)
        };
        block_on(&url, async {
            let mut s = inner.store.list(path.as_ref());
            let mut out = Vec::new();
            inner.count(1, 0, 0);
            while out.len() < limit {
                let Some(meta) = s.next().await else { break };
                let meta = meta.map_err(|e| S3Error::from_store(&url, "list", e))?;
                out.push(ListEntry {
                    key: meta.location.to_string(),
                    size: meta.size,
                    etag: meta.e_tag,
                });
            }
            Ok(out)
        })
    }

    /// The sub-folders (as keys ending in `/`) and objects directly under the folder `prefix`.
    pub fn list_dir(&self, prefix: &str) -> Result<(Vec<String>, Vec<ListEntry>), S3Error> {
        let url = self.url(prefix);
        let inner = &self.inner;
        let path = if prefix.is_empty() {
            None
        } else {
            Some(inner.path(prefix)?)
        };
        let r = block_on(&url, async {
            inner.count(1, 0, 0);
            inner
                .store
                .list_with_delimiter(path.as_ref())
                .await
                .map_err(|e| S3Error::from_store(&url, "list", e))
        })?;
        let dirs = r.common_prefixes.iter().map(|p| format!("{p}/")).collect();
        let objects = r
            .objects
            .into_iter()
            .map(|m| ListEntry {
                key: m.location.to_string(),
                size: m.size,
                etag: m.e_tag,
            })
            .collect();
        Ok((dirs, objects))
    }

    /// Writes the whole object at `key` in one PUT. Without `force`, an existing object is
    /// refused ([`S3Error::Exists`]): by a `HEAD` first, then by the PUT's `If-None-Match: *`
    /// (which servers without conditional writes ignore; see the crate's docs for the race).
    pub fn put(&self, key: &str, data: Bytes, force: bool) -> Result<(), S3Error> {
        let url = self.url(key);
        if !force && self.exists(key)? {
            return Err(S3Error::Exists { url });
        }
        block_on(&url, self.inner.put_whole(key, data, force))
    }

    /// Deletes the object at `key` (no error when it is absent).
    pub fn delete(&self, key: &str) -> Result<(), S3Error> {
        let url = self.url(key);
        let path = self.inner.path(key)?;
        block_on(&url, async {
            self.inner.count(1, 0, 0);
            match self.inner.store.delete(&path).await {
                Ok(()) | Err(object_store::Error::NotFound { .. }) => Ok(()),
                Err(e) => Err(S3Error::from_store(&url, "DELETE", e)),
            }
        })
    }
}

impl Inner {
    pub async fn put_whole(&self, key: &str, data: Bytes, force: bool) -> Result<(), S3Error> {
        let path = self.path(key)?;
        let mode = if force {
            PutMode::Overwrite
        } else {
            PutMode::Create
        };
        self.count(1, 0, data.len() as u64);
        self.store
            .put_opts(
                &path,
                PutPayload::from_bytes(data),
                PutOptions {
                    mode,
                    ..PutOptions::default()
                },
            )
            .await
            .map(|_| ())
            .map_err(|e| S3Error::from_store(&self.url(key), "PUT", e))
    }
}
