//! The MAVLink PARAM protocol over the services' parameter tables: PARAM_REQUEST_LIST and
//! PARAM_REQUEST_READ are answered from the latest `param/table` of each owner; PARAM_SET goes
//! to the owner as a `param/set` request, and the PARAM_VALUE that answers it carries the value
//! the owner then holds: the new one, or the old one when it refused (with a STATUSTEXT saying
//! why).
//!
//! Indices: the owners' tables one after the other, control first, then the estimator (then
//! any other owner by name), each in its own order; `param_count` is the sum.
//!
//! Pure logic like [`crate::inbound`]: the shell feeds tables and messages in and carries the
//! [`Action`]s out.

use crate::action::Action;
use ipc_types::{Header, Name16, ParamEntry, ParamSet, ParamSetResult, ParamTable, source};
use mavlink::dialects::common::*;

/// The owners whose tables come first, in this order.
const OWNER_ORDER: [&str; 2] = ["control", "estimator"];

/// A PARAM_SET unanswered this long is reported, and the cached value sent back.
const ANSWER_TIMEOUT_NS: u64 = 2_000_000_000;

#[derive(Debug, Clone)]
struct Pending {
    request_id: u32,
    id: Name16,
    owner: Name16,
    sent_ns: u64,
}

#[derive(Debug, Default)]
pub struct ParamMirror {
    tables: Vec<ParamTable>,
    pending: Vec<Pending>,
    next_request_id: u32,
}

fn owner_rank(owner: &str) -> (usize, String) {
    let rank = OWNER_ORDER
        .iter()
        .position(|o| *o == owner)
        .unwrap_or(OWNER_ORDER.len());
    (rank, owner.to_owned())
}

/// The value a ground station meant by the float it sent: its shortest decimal form (0.6, not
/// 0.60000002384), so the owner stores and saves what the operator typed.
pub fn value_from_mavlink(value: f32) -> f64 {
    format!("{value}").parse().unwrap_or(f64::from(value))
}

impl ParamMirror {
    pub fn new() -> Self {
        Self {
            next_request_id: 1,
            ..Self::default()
        }
    }

    /// The number of parameters across all owners seen.
    pub fn count(&self) -> usize {
        self.tables.iter().map(|t| t.entries().len()).sum()
    }

    fn entries(&self) -> impl Iterator<Item = (&ParamTable, &ParamEntry)> {
        self.tables
            .iter()
            .flat_map(|t| t.entries().iter().map(move |e| (t, e)))
    }

    /// The parameter called `id`: its global index and entry.
    pub fn find(&self, id: &str) -> Option<(usize, &ParamTable, &ParamEntry)> {
        self.entries()
            .enumerate()
            .find(|(_, (_, e))| e.id.as_str() == id)
            .map(|(i, (t, e))| (i, t, e))
    }

    fn value_message(&self, index: usize, entry: &ParamEntry) -> Action {
        Action::Reply(MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
            param_value: entry.value as f32,
            param_count: self.count() as u16,
            param_index: index as u16,
            param_id: entry.id.as_str().into(),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        }))
    }

    /// PARAM_REQUEST_LIST: every parameter.
    pub fn request_list(&self) -> Vec<Action> {
        self.entries()
            .enumerate()
            .map(|(i, (_, e))| self.value_message(i, e))
            .collect()
    }

    /// PARAM_REQUEST_READ: by index, or by name when the index is −1.
    pub fn request_read(&self, read: &PARAM_REQUEST_READ_DATA) -> Vec<Action> {
        let found = if read.param_index >= 0 {
            self.entries()
                .enumerate()
                .nth(read.param_index as usize)
                .map(|(i, (_, e))| (i, *e))
        } else {
            let id = read.param_id.to_str().unwrap_or("");
            self.find(id).map(|(i, _, e)| (i, *e))
        };
        match found {
            Some((i, entry)) => vec![self.value_message(i, &entry)],
            None => Vec::new(),
        }
    }

    /// PARAM_SET: a request to the owner (answered when its table comes back, see
    /// [`Self::table_seen`]), or refused when no owner has the parameter.
    pub fn set(&mut self, set: &PARAM_SET_DATA, now_ns: u64) -> Vec<Action> {
        let id = set.param_id.to_str().unwrap_or("").trim_end_matches('\0');
        let Some((_, table, _)) = self.find(id) else {
            return vec![Action::Refused(format!("PARAM_SET: no parameter {id}"))];
        };
        let owner = table.owner;
        let request_id = self.next_request_id;
        self.next_request_id = self.next_request_id.wrapping_add(1).max(1);
        self.pending.push(Pending {
            request_id,
            id: Name16::new(id),
            owner,
            sent_ns: now_ns,
        });
        vec![Action::ParamSet(ParamSet {
            header: Header::stamped(now_ns, source::TOOL),
            request_id,
            id: Name16::new(id),
            value: value_from_mavlink(set.param_value),
            ..ParamSet::default()
        })]
    }

    /// An owner's table arrived: PARAM_VALUE for every value that changed, and the answer to
    /// a pending PARAM_SET (its refusal said in a STATUSTEXT).
    pub fn table_seen(&mut self, table: &ParamTable) -> Vec<Action> {
        let owner = table.owner.as_str();
        let position = self.tables.iter().position(|t| t.owner.as_str() == owner);
        let before = match position {
            Some(i) => Some(std::mem::replace(&mut self.tables[i], *table)),
            None => {
                self.tables.push(*table);
                self.tables.sort_by_key(|t| owner_rank(t.owner.as_str()));
                None
            }
        };
        let mut actions = Vec::new();
        let mut sent: Vec<Name16> = Vec::new();
        if let Some(before) = before {
            for entry in table.entries() {
                let old = before.find(entry.id.as_str()).map(|(_, e)| e.value);
                if old != Some(entry.value)
                    && let Some((i, _, e)) = self.find(entry.id.as_str())
                {
                    actions.push(self.value_message(i, e));
                    sent.push(entry.id);
                }
            }
        }
        if let Some(p) = self
            .pending
            .iter()
            .position(|p| p.owner == table.owner && p.request_id == table.last_request_id)
        {
            let pending = self.pending.remove(p);
            if let Some((i, _, entry)) = self.find(pending.id.as_str()) {
                let entry = *entry;
                if !sent.contains(&pending.id) {
                    actions.push(self.value_message(i, &entry));
                }
                match table.last_result {
                    ParamSetResult::Applied | ParamSetResult::None => {}
                    ParamSetResult::OutOfRange => actions.push(Action::Refused(format!(
                        "{}: outside [{}, {}]",
                        entry.id, entry.min, entry.max
                    ))),
                    ParamSetResult::Invalid => actions.push(Action::Refused(format!(
                        "{}: {owner} config check",
                        entry.id
                    ))),
                    ParamSetResult::NotSaved => {
                        actions.push(Action::Notice(format!("{} set but not saved", entry.id)))
                    }
                }
            }
        }
        actions
    }

    /// Requests their owner did not answer in time: reported, and the value held sent back.
    pub fn tick(&mut self, now_ns: u64) -> Vec<Action> {
        let mut actions = Vec::new();
        let (late, waiting): (Vec<Pending>, Vec<Pending>) = std::mem::take(&mut self.pending)
            .into_iter()
            .partition(|p| now_ns.saturating_sub(p.sent_ns) > ANSWER_TIMEOUT_NS);
        self.pending = waiting;
        for pending in late {
            actions.push(Action::Notice(format!(
                "{}: no answer from {}",
                pending.id, pending.owner
            )));
            if let Some((i, _, entry)) = self.find(pending.id.as_str()) {
                let entry = *entry;
                actions.push(self.value_message(i, &entry));
            }
        }
        actions
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::ParamKind;

    fn table(owner: &str, entries: &[(&str, f64)]) -> ParamTable {
        let mut t = ParamTable {
            owner: Name16::new(owner),
            count: entries.len() as u32,
            ..ParamTable::default()
        };
        for (slot, (id, value)) in t.entries.iter_mut().zip(entries) {
            *slot = ParamEntry {
                id: Name16::new(id),
                value: *value,
                config_value: *value,
                min: 0.0,
                max: 5.0,
                kind: ParamKind::Real,
                reserved: 0,
            };
        }
        t
    }

    fn values(actions: &[Action]) -> Vec<(String, f32, u16, u16)> {
        actions
            .iter()
            .filter_map(|a| match a {
                Action::Reply(MavMessage::PARAM_VALUE(v)) => Some((
                    v.param_id.to_str().unwrap().to_owned(),
                    v.param_value,
                    v.param_index,
                    v.param_count,
                )),
                _ => None,
            })
            .collect()
    }

    fn set_message(id: &str, value: f32) -> PARAM_SET_DATA {
        PARAM_SET_DATA {
            param_value: value,
            target_system: 1,
            target_component: 1,
            param_id: id.into(),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        }
    }

    #[test]
    fn list_and_read_cover_both_owners_in_a_fixed_order() {
        let mut mirror = ParamMirror::new();
        // The estimator's table arrives first; control's still comes first in the list.
        mirror.table_seen(&table("estimator", &[("NAV_USE_DVL", 1.0)]));
        mirror.table_seen(&table("control", &[("STR_ETA", 0.5), ("STR_PHI", 0.1)]));
        assert_eq!(
            values(&mirror.request_list()),
            [
                ("STR_ETA".into(), 0.5, 0, 3),
                ("STR_PHI".into(), 0.1, 1, 3),
                ("NAV_USE_DVL".into(), 1.0, 2, 3)
            ]
        );
        let by_name = PARAM_REQUEST_READ_DATA {
            param_index: -1,
            target_system: 1,
            target_component: 1,
            param_id: "NAV_USE_DVL".into(),
        };
        assert_eq!(values(&mirror.request_read(&by_name))[0].2, 2);
        let by_index = PARAM_REQUEST_READ_DATA {
            param_index: 1,
            ..by_name
        };
        assert_eq!(values(&mirror.request_read(&by_index))[0].0, "STR_PHI");
        let missing = PARAM_REQUEST_READ_DATA {
            param_index: 9,
            ..by_name
        };
        assert!(mirror.request_read(&missing).is_empty());
    }

    #[test]
    fn a_set_goes_to_its_owner_and_is_answered_with_the_value_in_force() {
        let mut mirror = ParamMirror::new();
        mirror.table_seen(&table("control", &[("STR_ETA", 0.5)]));
        let actions = mirror.set(&set_message("STR_ETA", 0.6), 10);
        let [Action::ParamSet(request)] = &actions[..] else {
            panic!("{actions:?}");
        };
        assert_eq!(request.id.as_str(), "STR_ETA");
        assert_eq!(request.value, 0.6, "the typed value, not 0.6000000238");
        // The owner applied it.
        let mut applied = table("control", &[("STR_ETA", 0.6)]);
        applied.last_request_id = request.request_id;
        applied.last_result = ParamSetResult::Applied;
        let answer = mirror.table_seen(&applied);
        assert_eq!(values(&answer), [("STR_ETA".into(), 0.6, 0, 1)]);
        assert_eq!(answer.len(), 1, "{answer:?}");

        // Refused: the old value comes back, with the reason.
        let actions = mirror.set(&set_message("STR_ETA", 9.0), 20);
        let [Action::ParamSet(request)] = &actions[..] else {
            panic!("{actions:?}");
        };
        let mut refused = applied;
        refused.last_request_id = request.request_id;
        refused.last_result = ParamSetResult::OutOfRange;
        let answer = mirror.table_seen(&refused);
        assert_eq!(values(&answer), [("STR_ETA".into(), 0.6, 0, 1)]);
        assert!(
            matches!(&answer[1], Action::Refused(why) if why.contains("outside [0, 5]")),
            "{answer:?}"
        );

        // Unknown parameter: refused at once.
        assert!(matches!(
            &mirror.set(&set_message("NOPE", 1.0), 30)[..],
            [Action::Refused(_)]
        ));
        // No answer: reported after the time-out, with the value held.
        mirror.set(&set_message("STR_ETA", 1.0), 40);
        assert!(mirror.tick(40 + ANSWER_TIMEOUT_NS / 2).is_empty());
        let late = mirror.tick(40 + 2 * ANSWER_TIMEOUT_NS);
        assert!(matches!(&late[0], Action::Notice(n) if n.contains("no answer from control")));
        assert_eq!(values(&late), [("STR_ETA".into(), 0.6, 0, 1)]);
    }
}
