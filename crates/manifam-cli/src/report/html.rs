//! HTML building with escaping by default.
//!
//! Task names, parameter names, labels and configuration values are user text. Everything that is
//! not a literal in this crate goes through [`escape`], which replaces the five characters that
//! can end a text node or an attribute (`& < > " '`). The page also carries a Content Security
//! Policy that forbids every script, so a missed escape could not run code either.

use std::fmt::Write as _;

/// Escapes text for an HTML text node or a quoted attribute value.
pub fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// A page under construction. Methods taking `&str` text escape it; only [`Page::raw`] does not.
#[derive(Debug, Default)]
pub struct Page {
    body: String,
}

impl Page {
    /// Appends trusted markup written in this crate.
    pub fn raw(&mut self, markup: &str) -> &mut Self {
        self.body.push_str(markup);
        self
    }

    /// Appends escaped text.
    pub fn text(&mut self, text: &str) -> &mut Self {
        self.body.push_str(&escape(text));
        self
    }

    /// `<tag class="class">text</tag>` with the text escaped.
    pub fn element(&mut self, tag: &str, class: &str, text: &str) -> &mut Self {
        if class.is_empty() {
            let _ = write!(self.body, "<{tag}>{}</{tag}>", escape(text));
        } else {
            let _ = write!(
                self.body,
                "<{tag} class=\"{}\">{}</{tag}>",
                escape(class),
                escape(text)
            );
        }
        self
    }

    /// An image with a relative source and escaped alternative text.
    pub fn image(&mut self, src: &str, alt: &str, width: u32) -> &mut Self {
        let _ = write!(
            self.body,
            "<img src=\"{}\" alt=\"{}\" width=\"{width}\" loading=\"eager\">",
            escape(src),
            escape(alt)
        );
        self
    }

    /// A table: header cells and rows of already-built cell markup, with an optional class per row.
    pub fn table(
        &mut self,
        class: &str,
        header: &[&str],
        rows: &[(String, Vec<String>)],
    ) -> &mut Self {
        let _ = write!(self.body, "<table class=\"{}\"><thead><tr>", escape(class));
        for h in header {
            let _ = write!(self.body, "<th>{}</th>", escape(h));
        }
        self.body.push_str("</tr></thead><tbody>");
        for (row_class, cells) in rows {
            if row_class.is_empty() {
                self.body.push_str("<tr>");
            } else {
                let _ = write!(self.body, "<tr class=\"{}\">", escape(row_class));
            }
            for cell in cells {
                let _ = write!(self.body, "<td>{cell}</td>");
            }
            self.body.push_str("</tr>");
        }
        self.body.push_str("</tbody></table>");
        self
    }

    /// The whole document: doctype, head with title, policy and style, then the body.
    pub fn finish(self, title: &str, style: &str) -> String {
        format!(
            "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
             <meta http-equiv=\"Content-Security-Policy\" content=\"default-src 'none'; img-src 'self' file: data:; style-src 'unsafe-inline'\">\n\
             <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n\
             <title>{}</title>\n<style>{style}</style>\n</head>\n<body>\n{}\n</body>\n</html>\n",
            escape(title),
            self.body
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn escapes_every_markup_character() {
        assert_eq!(
            escape(r#"<script>alert('x' & "y")</script>"#),
            "&lt;script&gt;alert(&#39;x&#39; &amp; &quot;y&quot;)&lt;/script&gt;"
        );
        assert_eq!(escape("θ₇ plain"), "θ₇ plain");
    }

    #[test]
    fn page_helpers_escape_text_and_attributes() {
        let mut p = Page::default();
        p.element("td", "a\"b", "<b>").image("x\".png", "<alt>", 10);
        let html = p.finish("<t>", "");
        assert!(html.contains("<td class=\"a&quot;b\">&lt;b&gt;</td>"));
        assert!(html.contains("src=\"x&quot;.png\" alt=\"&lt;alt&gt;\""));
        assert!(html.contains("<title>&lt;t&gt;</title>"));
        assert!(!html.contains("<b>"));
    }
}
