//! Pictures: [`render`] draws world states and episodes (PNG, animated GIF), [`plot`] draws
//! learning curves from run logs (SVG), [`chart`] draws experiment results (lines against a
//! log axis, histograms), [`heatmap`] a value over a grid of agent and object counts;
//! [`page`] writes an episode as an HTML page to play and inspect in a browser;
//! [`learned`] shows what a finished run learned with all three.

pub mod chart;
pub mod heatmap;
pub mod learned;
pub mod page;
pub mod plot;
pub mod render;
