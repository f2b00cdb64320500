//! The sweep's self-contained HTML page.

use std::fmt::Write as _;

use anyhow::Result;
use base64::Engine as _;

use super::charts::short_name;
use super::{POOLED_NOTE, VariantResult, counts, missing, pooled, pooled_table, variants_table};
use crate::report::grid::escape;

/// `index.html`: the table, the plots (their SVG inlined) and every variant's contact sheets
/// as data URIs. A small script records on the body how many images failed to decode, how
/// many plots there are, how many of their texts run outside their image and how many cover a
/// data point, for the test that opens the page in a headless browser.
pub fn html(
    experiment: &str,
    variants: &[VariantResult],
    plots: &[(String, String)],
) -> Result<String> {
    let mut out = String::new();
    let _ = write!(
        out,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\
         <title>{0}: sweep report</title><style>{1}</style></head><body>\n<h1>{0}</h1>\n",
        escape(experiment),
        crate::report::PAGE_STYLE
    );
    let missing = missing(variants);
    let (all, built) = counts(variants);
    let _ = writeln!(
        out,
        "<p>{all} variants, {built} built.{}</p>",
        if missing.is_empty() {
            String::new()
        } else {
            format!(
                " <span class=\"missing\">Not built yet: {}.</span>",
                escape(&missing.join(", "))
            )
        }
    );
    let pooled = pooled(variants);
    if !pooled.is_empty() {
        out.push_str("<h2>Pooled over replicates</h2>\n");
        out.push_str(&pooled_table(&pooled).html());
        let _ = writeln!(
            out,
            "<p>{}</p>\n<h2>Every variant</h2>",
            escape(POOLED_NOTE)
        );
    }
    out.push_str(&variants_table(variants).html());
    out.push_str("<p>Rates with successes/trials and 95% Wilson intervals.</p>\n");
    if !plots.is_empty() {
        out.push_str("<h2>Plots</h2>\n");
        for (name, svg) in plots {
            let _ = writeln!(
                out,
                "<figure class=\"plot\" id=\"{}\">{svg}</figure>",
                escape(name)
            );
        }
    }
    out.push_str("<h2>Trials</h2>\n");
    for v in variants {
        let Some(b) = &v.built else { continue };
        for r in &b.rows {
            let Some(sheet) = &r.sheet else { continue };
            let bytes = std::fs::read(sheet)?;
            let _ = writeln!(
                out,
                "<figure><figcaption>{}: {}, {}</figcaption><img class=\"sheet\" alt=\"trials\" \
                 src=\"data:image/png;base64,{}\"></figure>",
                escape(&short_name(variants, v)),
                escape(&r.model),
                escape(&r.set),
                base64::engine::general_purpose::STANDARD.encode(&bytes)
            );
        }
    }
    out.push_str(
        "<script>window.addEventListener('load',function(){var bad=0;\
         document.querySelectorAll('img').forEach(function(i){if(!i.complete||i.naturalWidth===0)bad++;});\
         document.body.setAttribute('data-images',document.images.length);\
         document.body.setAttribute('data-broken-images',bad);\
         var plots=0,outside=[],over=[];\
         document.querySelectorAll('figure.plot svg').forEach(function(svg){plots++;\
         var f=svg.getBoundingClientRect();\
         var dots=[].map.call(svg.querySelectorAll('circle'),function(c){return c.getBoundingClientRect();});\
         svg.querySelectorAll('text').forEach(function(t){var b=t.getBoundingClientRect(),n=svg.parentNode.id+': '+t.textContent;\
         if(b.left<f.left||b.top<f.top||b.right>f.right||b.bottom>f.bottom)outside.push(n);\
         dots.forEach(function(d){if(b.left<d.right&&d.left<b.right&&b.top<d.bottom&&d.top<b.bottom)over.push(n);});});});\
         document.body.setAttribute('data-plots',plots);\
         document.body.setAttribute('data-text-outside',outside.length);\
         document.body.setAttribute('data-text-over-points',over.length);\
         document.body.setAttribute('data-layout-faults',outside.concat(over).join(' | '));});</script>\n</body></html>\n"
    );
    Ok(out)
}
