//! The help a newcomer reads: every subcommand shows examples that parse, mentions only
//! options it has, and names its values in one style.

use clap::{CommandFactory, Parser};
use inertial_platform::cli::Cli;

/// Every subcommand's long help, as `inertial-platform SUB --help` prints it.
fn helps() -> Vec<(String, String)> {
    let mut cli = Cli::command();
    cli.build();
    cli.get_subcommands()
        .filter(|sub| sub.get_name() != "help")
        .map(|sub| {
            let mut sub = sub.clone();
            (
                sub.get_name().to_owned(),
                sub.render_long_help().to_string(),
            )
        })
        .collect()
}

#[test]
fn every_subcommand_has_examples_that_parse() {
    for (name, help) in helps() {
        let examples: Vec<&str> = help
            .split_once("Examples:")
            .unwrap_or_else(|| panic!("{name} --help has no examples"))
            .1
            .lines()
            .map(str::trim)
            .filter(|l| l.starts_with("inertial-platform "))
            .collect();
        assert!(!examples.is_empty(), "{name}: {help}");
        for example in examples {
            // The comment after `#` explains the example; the rest is the command.
            let command = example.split(" #").next().unwrap_or(example);
            let words: Vec<&str> = command.split_whitespace().collect();
            assert!(words.contains(&name.as_str()), "{name}: {example}");
            if let Err(e) = Cli::try_parse_from(&words) {
                panic!("{name}: example `{example}` does not parse: {e}");
            }
        }
    }
}

#[test]
fn help_mentions_only_options_the_subcommand_has() {
    let cli = Cli::command();
    let subcommands: Vec<String> = cli
        .get_subcommands()
        .map(|s| s.get_name().to_owned())
        .collect();
    for (name, help) in helps() {
        let sub = cli.find_subcommand(&name).expect("subcommand");
        let has = |option: &str| {
            sub.get_arguments().chain(cli.get_arguments()).any(|a| {
                a.get_long() == Some(option)
                    || a.get_all_aliases()
                        .is_some_and(|aliases| aliases.contains(&option))
            }) || option == "help"
        };
        let words: Vec<&str> = help.split_whitespace().collect();
        for (i, word) in words.iter().enumerate() {
            let Some(option) = word.strip_prefix("--") else {
                continue;
            };
            let option: String = option
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '-')
                .collect();
            // `identify --compensation-data` names another command's option.
            let other_command = i > 0
                && subcommands
                    .iter()
                    .any(|s| *s != name && words[i - 1].ends_with(s.as_str()));
            if option.is_empty() || other_command {
                continue;
            }
            assert!(
                has(&option),
                "{name} --help mentions --{option}, which {name} does not have"
            );
        }
    }
}

#[test]
fn value_names_are_upper_case_or_on_off() {
    for (name, help) in helps() {
        for rest in help.split('<').skip(1) {
            let Some((value, _)) = rest.split_once('>') else {
                continue;
            };
            assert!(
                value == "on|off" || !value.chars().any(|c| c.is_ascii_lowercase()),
                "{name} --help shows the value name <{value}>"
            );
        }
    }
}

/// The vibration condition's options state the range every command checks (faults' did not).
#[test]
fn amplitude_and_frequency_state_their_range() {
    for (name, help) in helps() {
        let lines: Vec<&str> = help.lines().collect();
        for (option, range) in [
            ("--amplitude <", "in [0, 90]"),
            ("--frequency <", "in [0, 50]"),
        ] {
            let Some(i) = lines
                .iter()
                .position(|l| l.trim_start().starts_with(option))
            else {
                continue;
            };
            let text = lines[i + 1..]
                .iter()
                .find(|l| !l.trim().is_empty())
                .copied()
                .unwrap_or("");
            assert!(text.contains(range), "{name} {option}...>: {text}");
        }
    }
}
