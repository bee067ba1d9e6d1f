//! The pipeline graph, derived and checked before anything starts: each stage's ports are its
//! kind's in the registry (clearance_messages::topics::PORTS, the one declaration the stages
//! themselves open), for the stages this run enables ([`derive`]); then every input with
//! exactly one publisher, no topic published twice, the supervisor's own Health published by
//! nobody else, each stage's `health_stage` one of its inputs' publishers, no cycle, and no
//! observer publishing what the safety path reads ([`check`]). The one edge from an observer into the
//! safety path is an operator control's (clearance_messages::topics::CONTROLS: the view's audio
//! pause requests to the alert), declared by the registry, never a stage's input or output, and
//! never data ([`control_edges`]).

use std::collections::BTreeMap;

use clearance_config::Invalid;
use clearance_messages::topics::ALERT;
use clearance_messages::Topic;

use crate::config::StageConfig;

/// A stage's place in the graph: its config and the `health_stage` its own table sets (None:
/// the stage has no such key, e.g. acquire, the alert or a test publisher).
pub struct Node<'a> {
    pub stage: &'a StageConfig,
    pub health_stage: Option<String>,
}

/// Every error of the graph, each naming the stage (`stages[i] (name).key`) and what is wrong.
pub fn check(nodes: &[Node]) -> Vec<Invalid> {
    let mut errors = Vec::new();
    let key = |i: usize, k: &str| format!("stages[{i}] ({}).{k}", nodes[i].stage.name);
    let names = Topic::names();

    // Topics known, and who publishes each.
    let mut publisher: BTreeMap<Topic, usize> = BTreeMap::new();
    for (i, n) in nodes.iter().enumerate() {
        let Some(name) = &n.stage.publishes else {
            continue;
        };
        match Topic::from_name(name) {
            None => errors.push(Invalid::not_one_of(
                key(i, "publishes"),
                "topic",
                name,
                &names,
            )),
            Some(Topic::Health) => errors.push(Invalid::new(
                key(i, "publishes"),
                format!("{name:?} is the supervisor's own topic"),
            )),
            Some(t) => {
                if let Some(&first) = publisher.get(&t) {
                    errors.push(Invalid::new(
                        key(i, "publishes"),
                        format!(
                            "{name:?} is already published by stage {:?}: every topic has one publisher",
                            nodes[first].stage.name
                        ),
                    ));
                } else {
                    publisher.insert(t, i);
                }
            }
        }
    }

    // Every input known and published (Health: by the supervisor itself).
    let mut upstream: Vec<Vec<usize>> = vec![Vec::new(); nodes.len()];
    for (i, n) in nodes.iter().enumerate() {
        for (j, name) in n.stage.inputs.iter().enumerate() {
            if n.stage.inputs[..j].contains(name) {
                errors.push(Invalid::new(
                    key(i, "inputs"),
                    format!("{name:?} is listed twice"),
                ));
                continue;
            }
            match Topic::from_name(name) {
                None => errors.push(Invalid::not_one_of(key(i, "inputs"), "topic", name, &names)),
                Some(Topic::Health) => {}
                Some(t) => match publisher.get(&t) {
                    None => errors.push(Invalid::new(
                        key(i, "inputs"),
                        format!("{name:?}: no enabled stage publishes it"),
                    )),
                    Some(&p) if p == i => errors.push(Invalid::new(
                        key(i, "inputs"),
                        format!("{name:?} is this stage's own output"),
                    )),
                    Some(&p) => {
                        upstream[i].push(p);
                        if nodes[p].stage.observer && !n.stage.observer {
                            errors.push(Invalid::new(
                                key(i, "inputs"),
                                format!(
                                    "{name:?} is published by the observer {:?}: the safety path reads nothing from an observer",
                                    nodes[p].stage.name
                                ),
                            ));
                        }
                    }
                },
            }
        }
    }

    // health_stage: the stage that publishes one of this stage's inputs.
    for (i, n) in nodes.iter().enumerate() {
        let Some(h) = n.health_stage.as_deref().filter(|h| !h.is_empty()) else {
            continue;
        };
        let candidates: Vec<&str> = upstream[i]
            .iter()
            .map(|&p| nodes[p].stage.name.as_str())
            .collect();
        if !candidates.contains(&h) {
            let table = table_of(&n.stage.binary).unwrap_or("its table");
            let mut e = Invalid::new(
                key(i, "health_stage"),
                format!(
                    "[{table}] health_stage = {h:?} is not the publisher of one of its inputs ({})",
                    if candidates.is_empty() {
                        "it has none".to_owned()
                    } else {
                        candidates.join(", ")
                    }
                ),
            );
            e.suggestion = clearance_config::suggest::closest(h, &candidates);
            errors.push(e);
        }
    }

    // Operator controls are not data: no stage lists one (the reader takes it by itself, with no
    // deadline and no closed input when its publisher is down).
    for (i, n) in nodes.iter().enumerate() {
        let listed = n
            .stage
            .inputs
            .iter()
            .map(|t| ("inputs", t))
            .chain(n.stage.publishes.iter().map(|t| ("publishes", t)));
        for (k, name) in listed {
            let Some(c) = clearance_messages::topics::CONTROLS
                .iter()
                .find(|c| c.topic.name() == name)
            else {
                continue;
            };
            errors.push(Invalid::new(
                key(i, k),
                format!(
                    "{name:?} is an operator control ({} -> {}), not data: no stage lists it (the {} reads it by itself)",
                    c.publisher, c.reader, c.reader
                ),
            ));
        }
    }

    if let Some(cycle) = find_cycle(&upstream) {
        let path: Vec<&str> = cycle
            .iter()
            .map(|&i| nodes[i].stage.name.as_str())
            .collect();
        errors.push(Invalid::new(
            "stages",
            format!("the inputs form a cycle: {}", path.join(" -> ")),
        ));
    }
    errors
}

/// The operator-control edges of the stages `nodes`: (topic, publishing stage, reading stage),
/// for every control of the registry whose publisher and reader kinds both run. These are the
/// only edges allowed from an observer into the safety path: a control can only ask (the audio
/// pause silences the sound for at most 5 minutes), never feed a decision.
pub fn control_edges(stages: &[&StageConfig]) -> Vec<(Topic, usize, usize)> {
    let of_kind = |kind: &str| {
        stages
            .iter()
            .position(|s| s.kind().is_some_and(|p| p.stage == kind))
    };
    clearance_messages::topics::CONTROLS
        .iter()
        .filter_map(|c| Some((c.topic, of_kind(c.publisher)?, of_kind(c.reader)?)))
        .collect()
}

/// Sets every stage's `publishes` and `inputs` from its kind's ports: its inputs, and each of
/// its optional inputs that an enabled stage publishes (the alert's neural estimate only with
/// `use_neural`, `[alert] use_neural`: without it the alert does not read it). A stage of no
/// known kind has none. `stages` are the ones this run starts.
pub fn derive(stages: &mut [StageConfig], use_neural: bool) {
    let published: Vec<Topic> = stages
        .iter()
        .filter_map(|s| s.kind().and_then(|p| p.publishes))
        .collect();
    for s in stages.iter_mut() {
        let Some(ports) = s.kind() else {
            s.publishes = None;
            s.inputs.clear();
            continue;
        };
        let reads =
            |t: &&Topic| published.contains(t) && (ports.stage != ALERT.stage || use_neural);
        s.publishes = ports.publishes.map(|t| t.name().to_owned());
        s.inputs = ports
            .inputs
            .iter()
            .chain(ports.optional_inputs.iter().filter(reads))
            .map(|t| t.name().to_owned())
            .collect();
    }
}

/// The table a stage binary reads (`clearance-fk` reads `[fk]`), where it is one of the
/// pipeline's own stages with a table.
pub fn table_of(binary: &str) -> Option<&'static str> {
    let kind = clearance_messages::topics::ports_of_binary(binary)?.stage;
    clearance_config::TABLES
        .iter()
        .copied()
        .find(|t| *t == kind)
}

/// A cycle of the graph (`upstream[i]`: the stages stage `i` reads from), as the stages along it
/// with the first repeated at the end.
fn find_cycle(upstream: &[Vec<usize>]) -> Option<Vec<usize>> {
    #[derive(Clone, Copy, PartialEq)]
    enum Mark {
        New,
        OnPath,
        Done,
    }
    fn visit(i: usize, up: &[Vec<usize>], mark: &mut [Mark], path: &mut Vec<usize>) -> bool {
        mark[i] = Mark::OnPath;
        path.push(i);
        for &u in &up[i] {
            let m = mark[u];
            if m == Mark::OnPath {
                let start = path.iter().position(|&p| p == u).unwrap_or(0);
                path.drain(..start);
                path.push(u);
                return true;
            }
            if m == Mark::New && visit(u, up, mark, path) {
                return true;
            }
        }
        path.pop();
        mark[i] = Mark::Done;
        false
    }
    let mut mark = vec![Mark::New; upstream.len()];
    for i in 0..upstream.len() {
        let mut path = Vec::new();
        if mark[i] == Mark::New && visit(i, upstream, &mut mark, &mut path) {
            // The path runs downstream to upstream; show it in data-flow order.
            path.reverse();
            return Some(path);
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A stage whose ports are set by hand (the check must hold for any graph, also for one
    /// the registry cannot make).
    fn stage(name: &str, inputs: &[&str], publishes: Option<&str>) -> StageConfig {
        let mut s = listed(name);
        s.inputs = inputs.iter().map(|t| t.to_string()).collect();
        s.publishes = publishes.map(str::to_owned);
        s
    }

    /// An entry `name` of binary `clearance-<name>`, ports not derived yet.
    fn listed(name: &str) -> StageConfig {
        toml::from_str(&format!("name = {name:?}\nbinary = \"clearance-{name}\"\n")).unwrap()
    }

    fn errors(stages: &[StageConfig], health: &[Option<&str>]) -> Vec<String> {
        let nodes: Vec<Node> = stages
            .iter()
            .zip(health)
            .map(|(s, h)| Node {
                stage: s,
                health_stage: h.map(str::to_owned),
            })
            .collect();
        check(&nodes).iter().map(ToString::to_string).collect()
    }

    fn demo() -> Vec<StageConfig> {
        vec![
            stage("acquire", &[], Some("clearance/arm_state")),
            stage(
                "fk",
                &["clearance/arm_state"],
                Some("clearance/arm_geometry"),
            ),
            stage(
                "distance",
                &["clearance/arm_geometry"],
                Some("clearance/clearance"),
            ),
            stage(
                "infer",
                &["clearance/arm_state"],
                Some("clearance/neural_clearance"),
            ),
            stage(
                "alert",
                &["clearance/clearance", "clearance/neural_clearance"],
                Some("clearance/alert"),
            ),
        ]
    }

    const HEALTH: [Option<&str>; 5] = [None, Some("acquire"), Some("fk"), Some("acquire"), None];

    #[test]
    fn the_demo_graph_is_valid() {
        assert_eq!(errors(&demo(), &HEALTH), Vec::<String>::new());
    }

    #[test]
    fn unknown_topics_are_named_with_the_closest() {
        let mut s = demo();
        s[1].inputs = vec!["clearance/arm_stat".into()];
        let e = errors(&s, &[None; 5]);
        assert!(
            e.iter().any(|e| e.contains("stages[1] (fk).inputs")
                && e.contains("did you mean `clearance/arm_state`")),
            "{e:?}"
        );
    }

    #[test]
    fn an_input_nobody_publishes_and_a_topic_published_twice() {
        let mut s = demo();
        s.remove(3); // no infer: the alert's neural input has no publisher
        let e = errors(&s, &[None; 4]);
        assert!(
            e.iter()
                .any(|e| e.contains("(alert).inputs") && e.contains("no enabled stage")),
            "{e:?}"
        );
        let mut s = demo();
        s[3].publishes = Some("clearance/arm_geometry".into());
        let e = errors(&s, &[None; 5]);
        assert!(
            e.iter()
                .any(|e| e.contains("already published by stage \"fk\"")),
            "{e:?}"
        );
        let mut s = demo();
        s[0].publishes = Some("clearance/health".into());
        let e = errors(&s, &[None; 5]);
        assert!(e.iter().any(|e| e.contains("supervisor's own")), "{e:?}");
    }

    #[test]
    fn health_stage_must_publish_an_input() {
        let mut h = HEALTH;
        h[2] = Some("acquire"); // distance reads fk's output, not acquire's
        let e = errors(&demo(), &h);
        assert_eq!(e.len(), 1, "{e:?}");
        assert!(
            e[0].contains("(distance).health_stage") && e[0].contains("(fk)"),
            "{e:?}"
        );
        h[2] = Some("f");
        let e = errors(&demo(), &h);
        assert!(e[0].contains("did you mean `fk`"), "{e:?}");
    }

    #[test]
    fn cycles_are_found() {
        let mut s = demo();
        s[1].inputs = vec!["clearance/clearance".into()];
        let e = errors(&s, &[None; 5]);
        assert!(
            e.iter()
                .any(|e| e.contains("cycle") && e.contains("fk -> distance -> fk")),
            "{e:?}"
        );
    }

    #[test]
    fn the_safety_path_reads_nothing_from_an_observer() {
        let mut s = demo();
        s[3].observer = true; // infer as an observer, read by the alert
        let e = errors(&s, &[None; 5]);
        assert!(e.iter().any(|e| e.contains("observer \"infer\"")), "{e:?}");
    }

    /// The view's audio pause into the alert is the one observer -> safety path edge allowed, and
    /// only as the registry's control: listed as data it is refused, and an observer publishing
    /// anything the safety path reads still is.
    #[test]
    fn the_operator_control_is_the_one_edge_from_an_observer() {
        let mut s = demo();
        let mut view = stage("view", &["clearance/clearance", "clearance/alert"], None);
        view.observer = true;
        s.push(view);
        let mut health = HEALTH.to_vec();
        health.push(None);
        assert_eq!(errors(&s, &health), Vec::<String>::new());
        let refs: Vec<&StageConfig> = s.iter().collect();
        assert_eq!(
            control_edges(&refs),
            [(Topic::AlarmPause, 5, 4)],
            "view -> alert"
        );
        assert!(control_edges(&refs[..5]).is_empty(), "no view, no edge");

        // Written into the file as data: refused, on both ends.
        let mut listed = s.clone();
        listed[4].inputs.push("clearance/alarm_pause".into());
        listed[5].publishes = Some("clearance/alarm_pause".into());
        let e = errors(&listed, &health);
        for k in ["(alert).inputs", "(view).publishes"] {
            assert!(
                e.iter()
                    .any(|e| e.contains(k) && e.contains("is an operator control (view -> alert)")),
                "{k}: {e:?}"
            );
        }
        // Any other observer -> pipeline edge: refused as before.
        let mut other = s.clone();
        other.remove(2); // no distance stage: the view publishes Clearance instead
        other[4].publishes = Some("clearance/clearance".into());
        other[4].inputs = vec!["clearance/arm_geometry".into()];
        let e = errors(&other, &[None; 5]);
        assert!(
            e.iter().any(|e| e.contains("(alert).inputs")
                && e.contains("published by the observer \"view\"")),
            "{e:?}"
        );
    }

    #[test]
    fn the_graph_is_derived_from_the_binaries() {
        let mut s: Vec<StageConfig> = ["acquire", "fk", "distance", "infer", "alert"]
            .into_iter()
            .map(listed)
            .collect();
        derive(&mut s, true);
        let ports = |s: &[StageConfig]| -> Vec<(Vec<String>, Option<String>)> {
            s.iter()
                .map(|s| (s.inputs.clone(), s.publishes.clone()))
                .collect()
        };
        assert_eq!(ports(&s), ports(&demo()));
        assert_eq!(errors(&s, &HEALTH), Vec::<String>::new());
        // `[alert] use_neural = false`: the alert does not read the neural estimate.
        derive(&mut s, false);
        assert_eq!(s[4].inputs, ["clearance/clearance"]);
        // An observer reads what the run has; a binary of no known kind has no ports.
        let mut s: Vec<StageConfig> = ["acquire", "fk", "record", "view", "sim-gen3"]
            .into_iter()
            .map(listed)
            .collect();
        s[2].observer = true;
        s[3].observer = true;
        s.push(toml::from_str("name = \"pub\"\nbinary = \"/tmp/publisher\"\n").unwrap());
        derive(&mut s, true);
        assert_eq!(
            s[2].inputs,
            ["clearance/arm_state", "clearance/arm_geometry"]
        );
        assert_eq!(s[3].inputs, ["clearance/arm_geometry"]);
        assert_eq!(
            (s[2].publishes.as_deref(), s[3].publishes.as_deref()),
            (None, None)
        );
        assert!(s[4].inputs.is_empty() && s[4].publishes.is_none());
        assert!(s[5].inputs.is_empty() && s[5].publishes.is_none());
        // Without fk, distance's input has no publisher: still an error.
        let mut s: Vec<StageConfig> = ["acquire", "distance", "alert"]
            .into_iter()
            .map(listed)
            .collect();
        derive(&mut s, false);
        let e = errors(&s, &[None; 3]);
        assert!(
            e.iter().any(|e| e.contains("(distance).inputs")
                && e.contains("\"clearance/arm_geometry\": no enabled stage publishes it")),
            "{e:?}"
        );
    }

    #[test]
    fn tables_of_binaries() {
        assert_eq!(table_of("clearance-fk"), Some("fk"));
        assert_eq!(table_of("/x/target/release/clearance-alert"), Some("alert"));
        assert_eq!(
            table_of("clearance-sim-gen3"),
            None,
            "a kind without a table"
        );
        assert_eq!(table_of("clearance-record"), Some("record"));
        assert_eq!(table_of("clearance-supervisor"), None);
        assert_eq!(table_of("/tmp/mock-publisher"), None);
    }
}
