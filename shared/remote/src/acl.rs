//! zenoh's access control for the gateway, made from its config: every
//! peer with a certificate of the system's CA may read telemetry and ask
//! for the status; only the console certificates named may write the
//! command keys; everything else is denied.

use crate::keys::Keys;
use serde_json::{json, Value};

/// The `access_control` section of the gateway's zenoh config.
pub fn access_control(keys: &Keys, consoles: &[String]) -> Value {
    let rule = |id: &str, flow: &str, messages: &[&str], key: String| json!({ "id": id, "permission": "allow", "flows": [flow], "messages": messages, "key_exprs": [key] });
    let mut rules = vec![
        rule("telemetry-out", "egress", &["put"], keys.telemetry_all()),
        rule(
            "telemetry-subscribe",
            "ingress",
            &["declare_subscriber"],
            keys.telemetry_all(),
        ),
        rule("status-ask", "ingress", &["query"], keys.status()),
        rule(
            "status-answer",
            "egress",
            &["reply", "declare_queryable"],
            keys.status(),
        ),
    ];
    let mut policies = vec![json!({
        "rules": ["telemetry-out", "telemetry-subscribe", "status-ask", "status-answer"],
        "subjects": ["authenticated"],
    })];
    let mut subjects = vec![json!({ "id": "authenticated", "link_protocols": ["tls"] })];
    if !consoles.is_empty() {
        rules.push(rule(
            "command-in",
            "ingress",
            &["put", "query"],
            keys.commands_all(),
        ));
        rules.push(rule(
            "command-routes",
            "egress",
            &["declare_subscriber", "declare_queryable", "reply"],
            keys.commands_all(),
        ));
        subjects.push(
            json!({ "id": "consoles", "cert_common_names": consoles, "link_protocols": ["tls"] }),
        );
        policies
            .push(json!({ "rules": ["command-in", "command-routes"], "subjects": ["consoles"] }));
    }
    json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn allowed(acl: &Value, subject: &str, flow: &str, message: &str) -> Vec<String> {
        let rules: Vec<&str> = acl["policies"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|p| {
                p["subjects"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .any(|s| s == subject)
            })
            .flat_map(|p| {
                p["rules"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|r| r.as_str().unwrap())
            })
            .collect();
        acl["rules"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|r| rules.contains(&r["id"].as_str().unwrap()))
            .filter(|r| r["flows"].as_array().unwrap().iter().any(|f| f == flow))
            .filter(|r| {
                r["messages"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .any(|m| m == message)
            })
            .flat_map(|r| {
                r["key_exprs"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|k| k.as_str().unwrap().to_string())
            })
            .collect()
    }

    #[test]
    fn anyone_reads_only_consoles_write_commands() {
        let keys = Keys::new("sim").unwrap();
        let acl = access_control(&keys, &["console-1".into()]);
        assert_eq!(acl["default_permission"], "deny");
        assert_eq!(
            allowed(&acl, "authenticated", "ingress", "put"),
            Vec::<String>::new()
        );
        assert_eq!(
            allowed(&acl, "authenticated", "egress", "put"),
            [keys.telemetry_all()]
        );
        assert_eq!(
            allowed(&acl, "consoles", "ingress", "put"),
            [keys.commands_all()]
        );
        assert_eq!(
            allowed(&acl, "consoles", "ingress", "query"),
            [keys.commands_all()]
        );
        assert!(keys
            .input()
            .starts_with(keys.commands_all().trim_end_matches("**")));
        assert!(keys
            .command()
            .starts_with(keys.commands_all().trim_end_matches("**")));
        assert_eq!(acl["subjects"][1]["cert_common_names"][0], "console-1");
    }

    #[test]
    fn with_no_console_nobody_commands() {
        let acl = access_control(&Keys::new("sim").unwrap(), &[]);
        let text = acl.to_string();
        assert!(!text.contains("cmd"), "{text}");
    }
}
