//! PNG renderings of the plots' SVG (`--plot-format png`): resvg, pure Rust, with the
//! DejaVu Sans face built in, so that a PNG needs no system library or installed font and
//! reads the same on every machine.

use std::path::Path;
use std::sync::{Arc, LazyLock};

use resvg::tiny_skia;
use resvg::usvg::{self, fontdb};

use crate::output::OutputError;

/// The font database: DejaVu Sans, standing for every family the plots name.
static FONTS: LazyLock<Arc<fontdb::Database>> = LazyLock::new(|| {
    let mut db = fontdb::Database::new();
    db.load_font_data(dejavu::sans::regular().to_vec());
    db.load_font_data(dejavu::sans::bold().to_vec());
    db.set_sans_serif_family("DejaVu Sans");
    db.set_serif_family("DejaVu Sans");
    Arc::new(db)
});

fn err(path: &Path, reason: impl std::fmt::Display) -> OutputError {
    OutputError::Unrepresentable {
        path: path.to_path_buf(),
        format: "png".into(),
        reason: reason.to_string(),
    }
}

/// The PNG of `svg` at its own size in pixels (`path` names it in errors).
pub fn png(svg: &str, path: &Path) -> Result<Vec<u8>, OutputError> {
    let options = usvg::Options {
        font_family: "DejaVu Sans".into(),
        ..usvg::Options::default()
    };
    let fonts = usvg::FontdbResolver::new(|| FONTS.clone());
    let resolvers = usvg::Resolvers {
        font: &fonts,
        ..usvg::Resolvers::default()
    };
    let tree = usvg::Tree::from_str(svg, &options, &resolvers).map_err(|e| err(path, e))?;
    let size = tree.size().to_int_size();
    let mut pixmap = tiny_skia::Pixmap::new(size.width(), size.height()).ok_or_else(|| {
        err(
            path,
            format!("an image of {} x {} pixels", size.width(), size.height()),
        )
    })?;
    pixmap.fill(tiny_skia::Color::WHITE);
    resvg::render(
        &tree,
        tiny_skia::Transform::identity(),
        &mut pixmap.as_mut(),
    );
    pixmap.encode_png().map_err(|e| err(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_plot_renders_with_its_text() {
        // A 200 x 100 white page with black text: the PNG has that size and dark pixels
        // where the text is (the built-in face drew it; with no font there would be none).
        let svg = r#"<svg xmlns="http://www.w3.org/2000/svg" width="200" height="100"><rect width="200" height="100" fill="white"/><text x="10" y="60" font-family="sans-serif" font-size="40" fill="black">kappa</text></svg>"#;
        let bytes = png(svg, Path::new("t.png")).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
        let pixmap = tiny_skia::Pixmap::decode_png(&bytes).unwrap();
        assert_eq!((pixmap.width(), pixmap.height()), (200, 100));
        let dark = pixmap.pixels().iter().filter(|p| p.red() < 100).count();
        assert!(dark > 200, "{dark} dark pixels");
    }

    #[test]
    fn a_broken_svg_is_an_error_naming_the_file() {
        let e = png("<svg", Path::new("x.png")).unwrap_err();
        assert!(e.to_string().contains("x.png"), "{e}");
    }
}
