//! MetaImage reader (placeholder).
