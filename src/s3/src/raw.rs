//! Signed requests that `object_store` does not offer: listing the multipart uploads of a key,
//! and completing an upload with `If-None-Match: *`. They are signed by `object_store`'s own
//! SigV4 signer and sent through its HTTP client.

use std::time::{Duration, Instant};

use bytes::Bytes;
use http::{Method, StatusCode};
use object_store::aws::AwsAuthorizer;
use object_store::client::HttpRequestBody;
use quick_xml::events::Event;

use crate::client::Inner;
use crate::config::Credentials;
use crate::S3Error;

/// Percent-encodes `s` the S3 way: all but `A-Za-z0-9-_.~` (and `/` when `keep_slash`).
pub(crate) fn uri_encode(s: &str, keep_slash: bool) -> String {
    let mut out = String::with_capacity(s.len());
    for b in s.bytes() {
        if b.is_ascii_alphanumeric()
            || matches!(b, b'-' | b'_' | b'.' | b'~')
            || (keep_slash && b == b'/')
        {
            out.push(b as char);
        } else {
            out.push_str(&format!("%{b:02X}"));
        }
    }
    out
}

/// Whether an answer with `status` is worth sending again: 5xx and 429, but not 501 Not
/// Implemented or 505 HTTP Version Not Supported, which say the same every time (a server
/// without ListMultipartUploads answered 501 five times over 3.1 s of backoff before).
fn retryable_status(status: StatusCode) -> bool {
    (status.is_server_error()
        && status != StatusCode::NOT_IMPLEMENTED
        && status != StatusCode::HTTP_VERSION_NOT_SUPPORTED)
        || status == StatusCode::TOO_MANY_REQUESTS
}

impl Inner {
    fn base(&self) -> String {
        match &self.settings.endpoint {
            Some(e) => e.clone(),
            None => format!("https://s3.{}.amazonaws.com", self.settings.region),
        }
    }

    /// Sends a signed request, retrying 5xx, 429 and transport errors with backoff within the
    /// configured bounds. Returns the status and body of the last answer.
    pub(crate) async fn raw(
        &self,
        op: &'static str,
        method: Method,
        key: &str,
        query: &[(&str, &str)],
        headers: &[(&'static str, &str)],
        body: Bytes,
    ) -> Result<(StatusCode, Bytes), S3Error> {
        let url = self.url(key);
        let mut uri = format!("{}/{}", self.base(), self.bucket);
        if !key.is_empty() {
            uri.push('/');
            uri.push_str(&uri_encode(key, true));
        }
        for (i, (k, v)) in query.iter().enumerate() {
            uri.push(if i == 0 { '?' } else { '&' });
            uri.push_str(&uri_encode(k, false));
            if !v.is_empty() {
                uri.push('=');
                uri.push_str(&uri_encode(v, false));
            }
        }
        let started = Instant::now();
        let mut attempt = 0usize;
        loop {
            let mut builder = http::Request::builder().method(method.clone()).uri(&uri);
            for (k, v) in headers {
                builder = builder.header(*k, *v);
            }
            let mut req = builder
                .body(HttpRequestBody::from(body.clone()))
                .map_err(|e| S3Error::Invalid {
                    url: url.clone(),
                    detail: format!("cannot build the {op} request: {e}"),
                })?;
            if !matches!(self.settings.credentials, Credentials::Anonymous) {
                let cred = self
                    .store
                    .credentials()
                    .get_credential()
                    .await
                    .map_err(|e| S3Error::from_store(&url, op, e))?;
                AwsAuthorizer::new(&cred, "s3", &self.settings.region)
                    .try_authorize(&mut req, None)
                    .map_err(|e| S3Error::from_store(&url, op, e))?;
            }
            self.count(1, 0, 0);
            let outcome = match self.http.execute(req).await {
                Ok(resp) => {
                    let status = resp.status();
                    match tokio::time::timeout(self.opts.io_timeout, resp.into_body().bytes()).await
                    {
                        Ok(Ok(b)) => Ok((status, b)),
                        Ok(Err(e)) => Err(crate::error::chain(&e)),
                        Err(_) => Err(format!(
                            "no data for {} s",
                            self.opts.io_timeout.as_secs_f32()
                        )),
                    }
                }
                Err(e) => Err(crate::error::chain(&e)),
            };
            let retryable = match &outcome {
                Ok((s, _)) => retryable_status(*s),
                Err(_) => true,
            };
            let delay = Duration::from_millis(100 << attempt.min(4)).min(Duration::from_secs(2));
            if !retryable
                || attempt >= self.opts.max_retries
                || started.elapsed() + delay > self.opts.retry_timeout
            {
                return match outcome {
                    Ok(r) => Ok(r),
                    Err(detail) => Err(S3Error::Remote {
                        url,
                        op,
                        detail: format!("{detail} (after {} tries)", attempt + 1),
                    }),
                };
            }
            attempt += 1;
            tokio::time::sleep(delay).await;
        }
    }

    /// The ids of the multipart uploads in progress for exactly `key` (pages followed).
    pub(crate) async fn list_uploads(&self, key: &str) -> Result<Vec<String>, S3Error> {
        let mut ids = Vec::new();
        let mut markers: Option<(String, String)> = None;
        for _page in 0..10_000 {
            let mut q: Vec<(&str, &str)> = vec![("uploads", ""), ("prefix", key)];
            if let Some((k, u)) = &markers {
                q.push(("key-marker", k));
                q.push(("upload-id-marker", u));
            }
            let (status, body) = self
                .raw("list uploads", Method::GET, "", &q, &[], Bytes::new())
                .await?;
            let doc = String::from_utf8_lossy(&body);
            if !status.is_success() {
                return Err(answer_error(&self.url(key), "list uploads", status, &doc));
            }
            let page = parse_uploads(&doc).map_err(|detail| S3Error::Invalid {
                url: self.url(key),
                detail: format!("list uploads: {detail}"),
            })?;
            ids.extend(
                page.uploads
                    .into_iter()
                    .filter(|(k, _)| k == key)
                    .map(|(_, id)| id),
            );
            match (page.truncated, page.next_key, page.next_upload) {
                (true, Some(k), Some(u)) => markers = Some((k, u)),
                _ => return Ok(ids),
            }
        }
        Ok(ids)
    }

    /// Completes upload `id` of `key` with `parts` (number, entity tag), refusing to replace an
    /// existing object unless `force` (`If-None-Match: *`).
    pub(crate) async fn complete(
        &self,
        key: &str,
        id: &str,
        parts: &[(u32, String)],
        force: bool,
    ) -> Result<(), S3Error> {
        let url = self.url(key);
        let mut xml = String::from("<CompleteMultipartUpload>");
        for (n, etag) in parts {
            xml.push_str(&format!(
                "<Part><PartNumber>{n}</PartNumber><ETag>{}</ETag></Part>",
                quick_xml::escape::escape(etag.as_str())
            ));
        }
        xml.push_str("</CompleteMultipartUpload>");
        let headers: &[(&'static str, &str)] = if force {
            &[("content-type", "application/xml")]
        } else {
            &[("content-type", "application/xml"), ("if-none-match", "*")]
        };
        let (status, body) = self
            .raw(
                "complete upload",
                Method::POST,
                key,
                &[("uploadId", id)],
                headers,
                Bytes::from(xml),
            )
            .await?;
        let doc = String::from_utf8_lossy(&body);
        if status == StatusCode::PRECONDITION_FAILED
            || (status == StatusCode::CONFLICT && !force)
            || doc.contains("<Code>PreconditionFailed</Code>")
        {
            return Err(S3Error::Exists { url });
        }
        // S3 may answer 200 and report a failure in the body
        if !status.is_success() || doc.contains("<Error>") {
            return Err(answer_error(&url, "complete upload", status, &doc));
        }
        Ok(())
    }
}

/// An error for a non-success answer, with the S3 error code and message of its body.
pub(crate) fn answer_error(url: &str, op: &'static str, status: StatusCode, doc: &str) -> S3Error {
    let code = xml_field(doc, "Code").unwrap_or_default();
    let message = xml_field(doc, "Message").unwrap_or_default();
    let detail = format!("{status} {code} {message}").trim().to_string();
    match status {
        StatusCode::NOT_FOUND => S3Error::NotFound {
            url: url.to_string(),
            detail,
        },
        StatusCode::FORBIDDEN | StatusCode::UNAUTHORIZED => S3Error::Denied {
            url: url.to_string(),
            detail,
        },
        _ => S3Error::Remote {
            url: url.to_string(),
            op,
            detail,
        },
    }
}

fn xml_field(doc: &str, name: &str) -> Option<String> {
    let open = format!("<{name}>");
    let close = format!("</{name}>");
    let a = doc.find(&open)? + open.len();
    let b = doc[a..].find(&close)? + a;
    Some(doc[a..b].to_string())
}

#[derive(Debug, Default, PartialEq, Eq)]
struct UploadsPage {
    uploads: Vec<(String, String)>,
    truncated: bool,
    next_key: Option<String>,
    next_upload: Option<String>,
}

/// Parses a `ListMultipartUploadsResult` document.
fn parse_uploads(doc: &str) -> Result<UploadsPage, String> {
    let mut r = quick_xml::Reader::from_str(doc);
    let mut page = UploadsPage::default();
    let mut stack: Vec<String> = Vec::new();
    let mut text = String::new();
    let (mut key, mut id) = (None::<String>, None::<String>);
    loop {
        match r.read_event().map_err(|e| e.to_string())? {
            Event::Start(e) => {
                let name = String::from_utf8_lossy(e.local_name().as_ref()).into_owned();
                if name == "Upload" {
                    key = None;
                    id = None;
                }
                stack.push(name);
                text.clear();
            }
            Event::Text(t) => text.push_str(&t.decode().map_err(|e| e.to_string())?),
            Event::GeneralRef(g) => {
                let name = g.decode().map_err(|e| e.to_string())?;
                let resolved = match name.as_ref() {
                    "amp" => Some('&'),
                    "lt" => Some('<'),
                    "gt" => Some('>'),
                    "quot" => Some('"'),
                    "apos" => Some('\''),
                    n => n
                        .strip_prefix("#x")
                        .and_then(|h| u32::from_str_radix(h, 16).ok())
                        .or_else(|| n.strip_prefix('#').and_then(|d| d.parse().ok()))
                        .and_then(char::from_u32),
                };
                text.push(resolved.ok_or_else(|| format!("unknown entity &{name};"))?);
            }
            Event::End(_) => {
                let name = stack.pop().unwrap_or_default();
                let parent = stack.last().map(String::as_str);
                let value = std::mem::take(&mut text);
                match (parent, name.as_str()) {
                    (Some("Upload"), "Key") => key = Some(value),
                    (Some("Upload"), "UploadId") => id = Some(value),
                    (_, "Upload") => {
                        if let (Some(k), Some(i)) = (key.take(), id.take()) {
                            page.uploads.push((k, i));
                        }
                    }
                    (_, "IsTruncated") => page.truncated = value.trim() == "true",
                    (_, "NextKeyMarker") => page.next_key = Some(value),
                    (_, "NextUploadIdMarker") => page.next_upload = Some(value),
                    _ => {}
                }
            }
            Event::Eof => break,
            _ => {}
        }
    }
    Ok(page)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn encodes_keys_the_s3_way() {
        assert_eq!(uri_encode("a b/c+d~e", true), "a%20b/c%2Bd~e");
        assert_eq!(uri_encode("a/b", false), "a%2Fb");
        assert_eq!(uri_encode("é", true), "%C3%A9");
    }

    #[test]
    fn only_answers_that_may_change_are_retried() {
        let retried: Vec<u16> = (100..600)
            .filter(|&c| retryable_status(StatusCode::from_u16(c).unwrap()))
            .collect();
        let want: Vec<u16> = std::iter::once(429)
            .chain((500..600).filter(|c| *c != 501 && *c != 505))
            .collect();
        assert_eq!(retried, want);
    }

    #[test]
    fn parses_a_list_uploads_page() {
        let doc = r#"<?xml version="1.0" encoding="UTF-8"?>
<ListMultipartUploadsResult xmlns="http://s3.amazonaws.com/doc/2006-03-01/">
  <Bucket>b</Bucket><KeyMarker></KeyMarker><NextKeyMarker>out/a&amp;b.vbk</NextKeyMarker>
  <NextUploadIdMarker>id2</NextUploadIdMarker><IsTruncated>true</IsTruncated>
  <Upload><Key>out/a&amp;b.vbk</Key><UploadId>id1</UploadId><Initiated>2026-01-01T00:00:00Z</Initiated></Upload>
  <Upload><Key>out/a&amp;b.vbk.2</Key><UploadId>id2</UploadId></Upload>
</ListMultipartUploadsResult>"#;
        let p = parse_uploads(doc).unwrap();
        assert_eq!(
            p.uploads,
            vec![
                ("out/a&b.vbk".to_string(), "id1".to_string()),
                ("out/a&b.vbk.2".to_string(), "id2".to_string())
            ]
        );
        assert!(p.truncated);
        assert_eq!(p.next_key.as_deref(), Some("out/a&b.vbk"));
        assert_eq!(p.next_upload.as_deref(), Some("id2"));
    }
}
