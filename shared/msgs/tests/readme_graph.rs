//! The README's picture of the processes is the system graph's: a process
//! or topic added to `msgs::graph` fails here until `capstan graph` is
//! pasted into the README again.

const README: &str = include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/../../README.md"));
const START: &str = "<!-- graph: `capstan graph` -->\n";
const END: &str = "<!-- /graph -->";

#[test]
fn the_readme_draws_the_system_graph() {
    let start = README.find(START).expect("the README marks its graph") + START.len();
    let end = start + README[start..].find(END).expect("the graph's end marker");
    assert_eq!(
        &README[start..end],
        msgs::graph::readme_section(),
        "the README's graph is not the system graph: paste `capstan graph` into it"
    );
}
