//! `vril tasks`: the ten tasks, what each asks, its splits and its success rule.

use vril_sim::tasks::TaskName;

/// The listing, one block per task.
pub fn listing() -> String {
    let mut s = String::new();
    for t in TaskName::ALL {
        match t.info() {
            Some(i) => {
                let split = |n: Option<usize>| {
                    n.map_or_else(
                        || "continuous (seeded)".to_owned(),
                        |n| format!("{n} states"),
                    )
                };
                s += &format!(
                    "{:<16} {}\n{:<16} train: {}; test: {}; limit {} ticks; Table I length {}{}\n{:<16} success: {}\n{:<16} failures detected: {}\n",
                    t.as_str(),
                    i.description,
                    "",
                    split(i.train_states),
                    split(i.test_states),
                    i.time_limit_ticks,
                    i.table_i_length,
                    if i.uses_left_arm {
                        "; uses the left arm"
                    } else {
                        ""
                    },
                    "",
                    i.success_rule,
                    "",
                    i.typical_failures.join("; ")
                );
            }
            None => s += &format!("{:<16} (not built yet)\n", t.as_str()),
        }
    }
    s
}

/// The listing as JSON.
pub fn json() -> serde_json::Value {
    serde_json::Value::Array(
        TaskName::ALL
            .iter()
            .map(|t| {
                serde_json::json!({
                    "name": t.as_str(),
                    "implemented": t.implemented(),
                    "info": t.info(),
                })
            })
            .collect(),
    )
}
