//! The app's colours, a leaf every panel and plot may use: the series of a
//! plot and its legend.

use egui::Color32;

/// The colour of series `k` of a plot (the same in the plot and its legend).
pub fn series_color(k: usize) -> Color32 {
    const C: [Color32; 8] = [
        Color32::from_rgb(31, 119, 180),
        Color32::from_rgb(255, 127, 14),
        Color32::from_rgb(44, 160, 44),
        Color32::from_rgb(214, 39, 40),
        Color32::from_rgb(148, 103, 189),
        Color32::from_rgb(140, 86, 75),
        Color32::from_rgb(227, 119, 194),
        Color32::from_rgb(23, 190, 207),
    ];
    C[k % C.len()]
}
