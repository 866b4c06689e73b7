//! `auv param`: the services' tunable parameters from a shell, over the same `param/table` and
//! `param/set` topics the ground link uses.

use auv_runtime::{Bus, Domain, monotonic_ns};
use ipc_types::topics::{PARAM_SET, PARAM_TABLE};
use ipc_types::{Header, Name16, ParamSet, ParamSetResult, ParamTable, source};
use std::io::Write;

const MS: u64 = 1_000_000;

/// The owners hand their table to a new subscriber within a second; wait a little longer.
const TABLE_WAIT_NS: u64 = 2_500 * MS;

/// Every owner's latest table, waiting up to `wait_ns` for them to arrive.
fn tables(bus: &Bus, wait_ns: u64) -> anyhow::Result<Vec<ParamTable>> {
    let subscriber = bus.subscriber(PARAM_TABLE)?;
    let start = monotonic_ns();
    let mut tables: Vec<ParamTable> = Vec::new();
    while monotonic_ns() - start < wait_ns {
        match subscriber.receive()? {
            Some(table) => {
                match tables.iter_mut().find(|t| t.owner == table.owner) {
                    Some(slot) => *slot = *table,
                    None => tables.push(*table),
                }
                // Both owners of the shipped stack: no need to wait on.
                if tables.len() >= 2 {
                    break;
                }
            }
            None => std::thread::sleep(std::time::Duration::from_millis(20)),
        }
    }
    tables.sort_by(|a, b| a.owner.as_str().cmp(b.owner.as_str()));
    Ok(tables)
}

/// `auv param list [ID_PREFIX]`: owner, name, value, the config's value and the range.
pub fn list(
    domain: &Domain,
    prefix: Option<&str>,
    json: bool,
    out: &mut impl Write,
) -> anyhow::Result<()> {
    let bus = Bus::open(domain, "auv-param")?;
    let tables = tables(&bus, TABLE_WAIT_NS)?;
    if tables.is_empty() {
        anyhow::bail!(
            "no parameter tables in domain `{}` (is a stack running? control and the estimator publish them)",
            domain.name()
        );
    }
    if json {
        for table in &tables {
            serde_json::to_writer(&mut *out, table)?;
            writeln!(out)?;
        }
        return Ok(());
    }
    writeln!(
        out,
        "{:<10} {:<16} {:>12} {:>12} {:>10} {:>10}",
        "OWNER", "PARAM", "VALUE", "CONFIG", "MIN", "MAX"
    )?;
    for table in &tables {
        for e in table.entries() {
            if prefix.is_some_and(|p| !e.id.as_str().starts_with(p)) {
                continue;
            }
            let changed = if e.value != e.config_value { "*" } else { "" };
            writeln!(
                out,
                "{:<10} {:<16} {:>11}{changed:1} {:>12} {:>10} {:>10}",
                table.owner.as_str(),
                e.id.as_str(),
                e.value,
                e.config_value,
                e.min,
                e.max
            )?;
        }
    }
    Ok(())
}

/// `auv param set ID VALUE`: the owner's answer, or an error when it refused or did not answer.
pub fn set(domain: &Domain, id: &str, value: f64, out: &mut impl Write) -> anyhow::Result<()> {
    let bus = Bus::open(domain, "auv-param")?;
    let subscriber = bus.subscriber(PARAM_TABLE)?;
    let known = tables(&bus, TABLE_WAIT_NS)?;
    let Some(owner) = known.iter().find(|t| t.find(id).is_some()).map(|t| t.owner) else {
        let names: Vec<&str> = known
            .iter()
            .flat_map(|t| t.entries().iter().map(|e| e.id.as_str()))
            .collect();
        anyhow::bail!(
            "no parameter `{id}`; the parameters are: {}",
            names.join(", ")
        );
    };
    // Distinct from the ground link's small counter and from another `auv param` at once.
    let request_id = 0x8000_0000 | (std::process::id() & 0x7fff_ffff);
    let mut publisher = bus.publisher(PARAM_SET)?;
    publisher.publish(&ParamSet {
        header: Header::stamped(monotonic_ns(), source::TOOL),
        request_id,
        id: Name16::new(id),
        value,
        ..ParamSet::default()
    })?;
    let start = monotonic_ns();
    while monotonic_ns() - start < 3_000 * MS {
        match subscriber.receive()? {
            Some(table) if table.owner == owner && table.last_request_id == request_id => {
                let (_, entry) = table.find(id).expect("the owner's own parameter");
                return match table.last_result {
                    ParamSetResult::Applied => {
                        writeln!(out, "{id} = {} ({})", entry.value, owner.as_str())?;
                        Ok(())
                    }
                    ParamSetResult::NotSaved => {
                        writeln!(
                            out,
                            "{id} = {} ({}), NOT SAVED",
                            entry.value,
                            owner.as_str()
                        )?;
                        Ok(())
                    }
                    ParamSetResult::OutOfRange => anyhow::bail!(
                        "{id}: {value} refused, outside [{}, {}] (0 or 1 for a flag); it stays {}",
                        entry.min,
                        entry.max,
                        entry.value
                    ),
                    ParamSetResult::Invalid | ParamSetResult::None => anyhow::bail!(
                        "{id}: {value} refused by {}'s config check (its log says why); it stays {}",
                        owner.as_str(),
                        entry.value
                    ),
                };
            }
            Some(_) => {}
            None => std::thread::sleep(std::time::Duration::from_millis(10)),
        }
    }
    anyhow::bail!("{id}: no answer from {} within 3 s", owner.as_str())
}
