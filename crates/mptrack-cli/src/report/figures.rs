//! The static figures of the run (SVG from `plot`), inline with their captions.

use std::fmt::Write as _;

use anyhow::bail;

use super::format::esc;

/// The figure's SVG for inline use: from `<svg` on, without the `xmlns` attributes (inline
/// SVG in HTML is in the SVG namespace already).
fn inline_svg(svg: &str) -> anyhow::Result<String> {
    let Some(start) = svg.find("<svg") else {
        bail!("a figure is not an SVG document (no <svg element)");
    };
    Ok(svg[start..]
        .replacen(" xmlns=\"http://www.w3.org/2000/svg\"", "", 1)
        .replacen(" xmlns:xlink=\"http://www.w3.org/1999/xlink\"", "", 1))
}

pub(super) fn figures(h: &mut String, figs: &[(String, String)]) -> anyhow::Result<()> {
    h.push_str("<h2 id=\"figures\">Figures</h2>\n");
    if figs.is_empty() {
        h.push_str("<p class=\"note\">No figures.</p>\n");
    }
    for (k, (svg, caption)) in figs.iter().enumerate() {
        writeln!(
            h,
            "<figure>\n{}\n<figcaption><b>Figure {}.</b> {}</figcaption>\n</figure>",
            inline_svg(svg)?,
            k + 1,
            esc(caption)
        )?;
    }
    Ok(())
}
