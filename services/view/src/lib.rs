//! clearance-view: the cart's operator display and the engineers' Foxglove endpoint.
//!
//! A process of the pipeline that only reads (Alert, Clearance, NeuralClearance, ArmGeometry,
//! Health), decimates to display rate and serves
//! - a self-contained web page (default `http://127.0.0.1:8080/`, [`web`], [`assets`]): the
//!   state with its reasons, the distances, the closest link pair, a 30 s plot, both arms as
//!   capsules, per-stage health and latency, pushed over a WebSocket at the frame rate;
//! - the Foxglove WebSocket protocol (default `ws://127.0.0.1:8765`, [`foxglove_out`]).
//!
//! Never on the safety path: its subscribers have no listeners and are polled ([`feed`]), the
//! servers run on their own threads with one pending frame per client, and the pipeline's
//! decision never depends on it (docs/view.md).

pub mod assets;
pub mod config;
pub mod feed;
pub mod foxglove_out;
pub mod model;
pub mod web;
pub mod words;
