//! The README is the front door: its tables stay one line per figure (every cell at most 160
//! characters; the stories behind the figures live in docs/performance.md), and scripts/demo
//! reads its cold-build estimate from the README's `scripts/demo` row, which must exist.

use std::path::PathBuf;

const MAX_CELL: usize = 160;

fn readme() -> String {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../README.md");
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The cells of a Markdown table row (None for other lines and the |---| separator rows).
fn cells(line: &str) -> Option<Vec<&str>> {
    let row = line.trim().strip_prefix('|')?.strip_suffix('|')?;
    let cells: Vec<&str> = row.split('|').map(str::trim).collect();
    let separator = cells
        .iter()
        .all(|c| !c.is_empty() && c.chars().all(|ch| matches!(ch, '-' | ':')));
    (!separator).then_some(cells)
}

/// Lines inside ``` fences or indented code blocks are no table rows.
fn table_rows(text: &str) -> Vec<(usize, &str)> {
    let mut fenced = false;
    let mut rows = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            continue;
        }
        if !fenced && !line.starts_with("    ") && line.trim_start().starts_with('|') {
            rows.push((i + 1, line));
        }
    }
    rows
}

#[test]
fn every_readme_table_cell_is_at_most_160_characters() {
    let text = readme();
    let rows = table_rows(&text);
    assert!(rows.len() > 10, "the README's tables were not found");
    let long: Vec<String> = rows
        .iter()
        .filter_map(|&(n, line)| Some((n, cells(line)?)))
        .flat_map(|(n, cells)| {
            cells
                .into_iter()
                .filter(|c| c.chars().count() > MAX_CELL)
                .map(move |c| format!("line {n}: {} characters: {c}", c.chars().count()))
        })
        .collect();
    assert!(
        long.is_empty(),
        "README cells over {MAX_CELL} characters (move the story to docs/performance.md):\n{}",
        long.join("\n")
    );
}

#[test]
fn the_cell_check_finds_a_long_cell_and_skips_separators_and_code() {
    let long = "x".repeat(MAX_CELL + 1);
    let text = format!(
        "| a | b |\n|---|:-:|\n| ok | {long} |\n    | code | {long} |\n```\n| {long} |\n```\n"
    );
    let rows = table_rows(&text);
    assert_eq!(rows.iter().map(|r| r.0).collect::<Vec<_>>(), [1, 2, 3]);
    assert_eq!(cells(rows[1].1), None);
    let cells = cells(rows[2].1).unwrap();
    assert_eq!(cells[1].chars().count(), MAX_CELL + 1);
}

/// scripts/demo prints the figure of the README's `scripts/demo` row (second cell) before the
/// build: the same text in both places, kept in one.
#[test]
fn the_demo_reads_its_cold_build_figure_from_the_readme() {
    let text = readme();
    let figure = table_rows(&text)
        .into_iter()
        .filter_map(|(_, line)| cells(line))
        .find(|c| c.first() == Some(&"`scripts/demo`"))
        .map(|c| c[1].to_owned())
        .expect("a README table row whose first cell is `scripts/demo`");
    assert!(figure.contains("min"), "the cold build's time: {figure}");
    let script =
        std::fs::read_to_string(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scripts/demo"))
            .unwrap();
    assert!(
        script.contains("README.md") && script.contains("`scripts\\/demo`"),
        "scripts/demo reads the figure from the README's row"
    );
}
