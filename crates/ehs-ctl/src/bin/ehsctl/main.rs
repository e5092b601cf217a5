//! `ehsctl`: the operator's command line for ehsd, over its control socket.

mod human;

use std::io::{self, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use ehs_ctl::{
    Client, ClientError, DEFAULT_SOCKET, DEFAULT_TELEMETRY_HZ, MAX_TELEMETRY_HZ, Request, Response,
    TelemetryLine, is_csv_path,
};

/// Control and monitor ehsd over its Unix socket.
#[derive(Debug, Parser)]
#[command(name = "ehsctl", version)]
struct Cli {
    /// The daemon's control socket.
    #[arg(
        long,
        global = true,
        env = "EHSD_SOCKET",
        default_value = DEFAULT_SOCKET,
        value_name = "PATH"
    )]
    socket: PathBuf,
    /// Print the daemon's raw JSON responses instead of text.
    #[arg(long, global = true)]
    json: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Show the safety state, latched fault, timing and joint readings.
    Status,
    /// Arm: count valid sensor frames towards armed (from disabled).
    Arm,
    /// Start closed-loop control (from armed).
    Start {
        /// Trajectory to select first: sine, step, gait or a .csv file.
        trajectory: Option<String>,
    },
    /// Controlled (category 1) stop.
    Stop,
    /// Emergency stop: remove energy at once (category 0).
    Estop,
    /// Clear a latched fault or e-stop (back to disabled, de-energised).
    Reset,
    /// Re-read the daemon's configuration file.
    Reload,
    /// Select the trajectory for the next start.
    Trajectory {
        /// sine, step, gait or a .csv file.
        #[arg(value_name = "NAME|FILE")]
        name: String,
    },
    /// Stream telemetry until interrupted (or --count lines).
    Telemetry {
        /// Lines per second.
        #[arg(
            long,
            value_name = "HZ",
            default_value_t = DEFAULT_TELEMETRY_HZ,
            value_parser = clap::value_parser!(u32).range(1..=i64::from(MAX_TELEMETRY_HZ))
        )]
        rate: u32,
        /// Stop after N lines.
        #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
        count: Option<u64>,
    },
}

/// Why `ehsctl` exits without success.
enum Failure {
    /// Print `ehsctl: error: ...` and exit 1.
    Message(String),
    /// Already shown (a `--json` error response); exit 1.
    Reported,
    /// Standard output was closed (e.g. piped into `head`): stop quietly.
    StdoutClosed,
}

impl From<String> for Failure {
    fn from(message: String) -> Self {
        Self::Message(message)
    }
}

impl From<ClientError> for Failure {
    fn from(error: ClientError) -> Self {
        Self::Message(error.to_string())
    }
}

impl From<io::Error> for Failure {
    fn from(error: io::Error) -> Self {
        if error.kind() == io::ErrorKind::BrokenPipe {
            Self::StdoutClosed
        } else {
            Self::Message(format!("cannot write to standard output: {error}"))
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(&cli, &mut io::stdout().lock()) {
        Ok(()) | Err(Failure::StdoutClosed) => ExitCode::SUCCESS,
        Err(Failure::Reported) => ExitCode::FAILURE,
        Err(Failure::Message(message)) => {
            eprintln!("ehsctl: error: {message}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: &Cli, out: &mut impl Write) -> Result<(), Failure> {
    let request = request(&cli.command)?;
    let mut client = Client::connect(&cli.socket)?;
    let (response, raw) = client.request(&request)?;
    if let Response::Error(error) = &response {
        return Err(if cli.json {
            writeln!(out, "{raw}")?;
            Failure::Reported
        } else {
            Failure::Message(error.clone())
        });
    }
    if let Command::Telemetry { count, .. } = cli.command {
        let Response::Telemetry { .. } = response else {
            return Err(Failure::Message(format!(
                "unexpected answer to telemetry: {raw}"
            )));
        };
        return telemetry(&mut client, count, cli.json, out);
    }
    if cli.json {
        writeln!(out, "{raw}")?;
        return Ok(());
    }
    match response {
        Response::Status(status) => write!(out, "{}", human::status(&status))?,
        Response::Done { message } => writeln!(out, "{}", message.as_deref().unwrap_or("ok"))?,
        Response::Telemetry { .. } | Response::Error(_) => {
            return Err(Failure::Message(format!("unexpected answer: {raw}")));
        }
    }
    Ok(())
}

/// Prints telemetry lines until `count` (forever if None) or the daemon stops.
fn telemetry(
    client: &mut Client,
    count: Option<u64>,
    json: bool,
    out: &mut impl Write,
) -> Result<(), Failure> {
    if !json {
        writeln!(out, "{}", human::TELEMETRY_HEADER)?;
    }
    let mut printed = 0;
    while count.is_none_or(|n| printed < n) {
        let line = client.read_line()?;
        let sample: TelemetryLine = serde_json::from_str(&line)
            .map_err(|e| format!("invalid telemetry line from ehsd: {e}"))?;
        if json {
            writeln!(out, "{line}")?;
        } else {
            writeln!(out, "{}", human::telemetry_row(&sample))?;
        }
        out.flush()?;
        printed += 1;
    }
    Ok(())
}

fn request(command: &Command) -> Result<Request, String> {
    Ok(match command {
        Command::Status => Request::Status,
        Command::Arm => Request::Arm,
        Command::Start { trajectory } => Request::Start {
            trajectory: trajectory.as_deref().map(resolve_trajectory).transpose()?,
        },
        Command::Stop => Request::Stop,
        Command::Estop => Request::Estop,
        Command::Reset => Request::Reset,
        Command::Reload => Request::Reload,
        Command::Trajectory { name } => Request::Trajectory {
            name: resolve_trajectory(name)?,
        },
        Command::Telemetry { rate, .. } => Request::Telemetry {
            rate_hz: Some(*rate),
        },
    })
}

/// Makes a relative `.csv` path absolute (the daemon runs in another directory); other
/// names go to the daemon unchanged, which validates them.
fn resolve_trajectory(name: &str) -> Result<String, String> {
    if !is_csv_path(name) || Path::new(name).is_absolute() {
        return Ok(name.to_owned());
    }
    let absolute = std::path::absolute(name)
        .map_err(|e| format!("cannot resolve trajectory file {name}: {e}"))?;
    absolute.into_os_string().into_string().map_err(|p| {
        format!(
            "trajectory path {} is not valid UTF-8",
            Path::new(&p).display()
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relative_csv_paths_become_absolute_and_names_pass_unchanged() {
        let cwd = std::env::current_dir().unwrap();
        let resolved = resolve_trajectory("data/walk.csv").unwrap();
        assert_eq!(Path::new(&resolved), cwd.join("data/walk.csv"));
        assert_eq!(
            resolve_trajectory("/srv/walk.CSV").unwrap(),
            "/srv/walk.CSV"
        );
        assert_eq!(resolve_trajectory("gait").unwrap(), "gait");
        assert_eq!(resolve_trajectory("zigzag").unwrap(), "zigzag");
    }

    #[test]
    fn command_lines_map_to_requests() {
        let parse = |args: &[&str]| {
            let cli =
                Cli::try_parse_from(std::iter::once("ehsctl").chain(args.iter().copied())).unwrap();
            request(&cli.command).unwrap()
        };
        assert_eq!(parse(&["estop"]), Request::Estop);
        assert_eq!(parse(&["start"]), Request::Start { trajectory: None });
        assert_eq!(
            parse(&["start", "step", "--json"]),
            Request::Start {
                trajectory: Some("step".into())
            }
        );
        assert_eq!(
            parse(&["telemetry", "--rate", "1000"]),
            Request::Telemetry {
                rate_hz: Some(1000)
            }
        );
        assert_eq!(
            parse(&["telemetry"]),
            Request::Telemetry {
                rate_hz: Some(DEFAULT_TELEMETRY_HZ)
            }
        );
    }

    #[test]
    fn out_of_range_options_are_usage_errors() {
        for args in [
            &["ehsctl", "telemetry", "--rate", "0"][..],
            &["ehsctl", "telemetry", "--rate", "1001"],
            &["ehsctl", "telemetry", "--count", "0"],
            &["ehsctl", "trajectory"],
            &["ehsctl", "launch"],
        ] {
            assert!(Cli::try_parse_from(args).is_err(), "{args:?}");
        }
    }
}
