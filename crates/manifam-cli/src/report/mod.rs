//! `manifam report DIR`: a self-contained HTML report of a finished run.
