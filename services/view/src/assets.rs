//! The page's files, embedded in the binary (the cart is offline: nothing is fetched from
//! anywhere else). Hand-written HTML, CSS and JavaScript drawing on the browser's own canvas.

const INDEX: &str = include_str!("../assets/index.html");
const SCRIPT: &str = include_str!("../assets/view.js");
const STYLE: &str = include_str!("../assets/view.css");

/// Where the page carries this run's pause token.
const TOKEN_MARK: &str = "__CLEARANCE_PAUSE_TOKEN__";

/// The page with this run's pause token in it (the page's POST /pause sends it back).
pub fn index(token: &str) -> String {
    INDEX.replace(TOKEN_MARK, token)
}

/// Content type and body of the asset at `path` (the page itself: [`index`]).
pub fn get(path: &str) -> Option<(&'static str, &'static [u8])> {
    match path {
        "/" | "/index.html" => Some(("text/html; charset=utf-8", INDEX.as_bytes())),
        "/view.js" => Some(("text/javascript; charset=utf-8", SCRIPT.as_bytes())),
        "/view.css" => Some(("text/css; charset=utf-8", STYLE.as_bytes())),
        "/favicon.ico" => Some(("image/x-icon", b"")),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_page_references_only_its_own_files() {
        let (_, index) = super::get("/").unwrap();
        let index = std::str::from_utf8(index).unwrap();
        assert!(index.contains("/view.js") && index.contains("/view.css"));
        assert!(super::index("abc").contains("content=\"abc\""));
        for (_, body) in ["/", "/view.js", "/view.css"].map(|p| super::get(p).unwrap()) {
            let text = std::str::from_utf8(body).unwrap();
            assert!(!text.contains("http://") && !text.contains("https://"));
        }
        assert!(super::get("/../etc/passwd").is_none());
    }
}
