//! What an option schema is to every front end (docs/spec.md §9): an options struct declared
//! once with clap (flags, help, defaults) and serde (the JSON keys Python and Spark send),
//! documented from that one declaration ([`option_docs`]) and defaulted from it
//! ([`declared_defaults`]), so a default or a help text is written once for the CLI, for
//! serde's omitted keys and for Python's signatures and docstrings.

use serde::Serialize;

/// One option as every front end presents it: the key (Python's keyword, the JSON's key),
/// the flag, its default as JSON (null: none) and its help text.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct OptionDoc {
    pub name: String,
    pub flag: String,
    pub default: serde_json::Value,
    pub help: String,
}

/// The options struct `A` as a clap command of its own.
fn command<A: clap::Args>() -> clap::Command {
    A::augment_args(clap::Command::new("defaults"))
}

/// `A` with every option at its declared default (an empty command line parsed).
pub fn declared_defaults<A: clap::Args + clap::FromArgMatches>() -> A {
    let matches = command::<A>().get_matches_from(["defaults"]);
    A::from_arg_matches(&matches).expect("the declared defaults parse")
}

/// The options of `A`, in declaration order, each with its default as `defaults`
/// serialises it.
pub fn option_docs<A: clap::Args + Serialize>(defaults: &A) -> Vec<OptionDoc> {
    let defaults = serde_json::to_value(defaults).expect("the options serialise");
    command::<A>()
        .get_arguments()
        .filter_map(|arg| {
            let flag = arg.get_long()?.to_string();
            let name = arg.get_id().as_str().to_string();
            let help = arg.get_help().map(|h| h.to_string()).unwrap_or_default();
            Some(OptionDoc {
                default: defaults[&name].clone(),
                flag: format!("--{flag}"),
                name,
                help,
            })
        })
        .collect()
}

/// Options of schema `A` from their JSON object (omitted keys take the flags' defaults, as
/// `#[serde(default)]` declares); an unknown key is the error, prefixed by `what` and naming
/// the valid options.
pub fn from_json<A>(text: &str, what: &str) -> Result<A, String>
where
    A: clap::Args + clap::FromArgMatches + Serialize + serde::de::DeserializeOwned,
{
    serde_json::from_str(text).map_err(|e| {
        let names: Vec<String> = option_docs(&declared_defaults::<A>())
            .into_iter()
            .map(|o| o.name)
            .collect();
        format!("{what}: {e} (the options are {})", names.join(", "))
    })
}
