//! `ehsctl`: the operator's command line for ehsd, over its control socket.

mod human;
mod printable;
mod socket;
mod upload;

use std::io::{self, Write};
use std::path::PathBuf;
use std::process::ExitCode;

use clap::{CommandFactory, Parser};
use ehs_socket::{Client, ClientError, Request, Response, TelemetryLine, is_csv_path, send_estop};

use printable::{printable, printable_json};

/// Control and monitor ehsd over its Unix socket.
#[derive(Debug, Parser)]
#[command(name = "ehsctl", version)]
struct Cli {
    /// The daemon's control socket. Without it: `--config`'s `[daemon] socket_path`,
    /// then `$EHSD_SOCKET`, then /run/ehsd/ehsd.sock.
    #[arg(long, global = true, value_name = "PATH")]
    socket: Option<PathBuf>,
    /// The daemon's configuration file: only its `[daemon] socket_path` is read (relative
    /// paths are the working directory's, as for ehsd).
    #[arg(long, global = true, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Print the daemon's raw JSON responses instead of text.
    #[arg(long, global = true)]
    json: bool,
    /// With telemetry: stop after N samples.
    #[arg(long, global = true, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
    count: Option<u64>,
    /// The request (the socket protocol's own commands).
    #[command(subcommand)]
    command: Request,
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
    if cli.count.is_some() && !matches!(cli.command, Request::Telemetry { .. }) {
        Cli::command()
            .error(
                clap::error::ErrorKind::ArgumentConflict,
                "--count applies to telemetry only",
            )
            .exit();
    }
    match run(&cli, &mut io::stdout().lock()) {
        Ok(()) | Err(Failure::StdoutClosed) => ExitCode::SUCCESS,
        Err(Failure::Reported) => ExitCode::FAILURE,
        Err(Failure::Message(message)) => {
            eprintln!("ehsctl: error: {}", printable(&message));
            ExitCode::FAILURE
        }
    }
}

fn run(cli: &Cli, out: &mut impl Write) -> Result<(), Failure> {
    let socket = socket::find(cli.socket.as_deref(), cli.config.as_deref())?;
    if cli.command == Request::Estop {
        // Its own socket, which nothing on the control socket can crowd out.
        let (response, raw) = send_estop(&socket.path).map_err(|e| {
            Failure::Message(format!(
                "{e}; the e-stop is not confirmed{}",
                socket.hint_if_unreachable(&e.to_string())
            ))
        })?;
        return show(cli, out, response, &raw);
    }
    let requests = plan(&cli.command)?;
    let mut client = Client::connect(&socket.path).map_err(|e| {
        Failure::Message(format!("{e}{}", socket.hint_if_unreachable(&e.to_string())))
    })?;
    for request in &requests {
        let (response, raw) = client.request(request)?;
        let stream = matches!(request, Request::Telemetry { .. })
            && matches!(response, Response::Telemetry { .. });
        if stream {
            return telemetry(&mut client, cli.count, cli.json, out);
        }
        show(cli, out, response, &raw)?;
    }
    Ok(())
}

/// Prints one answer (raw with `--json`); an error answer is a failure.
fn show(cli: &Cli, out: &mut impl Write, response: Response, raw: &str) -> Result<(), Failure> {
    if cli.json {
        writeln!(out, "{}", printable_json(raw))?;
    }
    match response {
        Response::Error(_) if cli.json => Err(Failure::Reported),
        Response::Error(error) => Err(Failure::Message(error)),
        _ if cli.json => Ok(()),
        Response::Status(status) => Ok(write!(out, "{}", human::status(&status))?),
        Response::Done { message } => {
            writeln!(out, "{}", printable(message.as_deref().unwrap_or("ok")))?;
            Ok(())
        }
        Response::Telemetry { .. } => Err(Failure::Message(format!(
            "unexpected answer: {}",
            printable(raw)
        ))),
    }
}

/// The requests a command line sends: a `.csv` file is read here and uploaded (the
/// daemon opens no file a client names), then `start` runs it.
fn plan(command: &Request) -> Result<Vec<Request>, String> {
    Ok(match command {
        Request::Start {
            trajectory: Some(file),
        } if is_csv_path(file) => vec![
            upload::request(file, None)?,
            Request::Start { trajectory: None },
        ],
        Request::Trajectory { name, joint } if is_csv_path(name) => {
            vec![upload::request(name, joint.clone())?]
        }
        other => vec![other.clone()],
    })
}

/// Prints telemetry lines until `count` (forever if None) or the daemon stops.
fn telemetry(
    client: &mut Client,
    count: Option<u64>,
    json: bool,
    out: &mut impl Write,
) -> Result<(), Failure> {
    if !json {
        writeln!(out, "{}", human::telemetry_header())?;
    }
    let mut printed = 0;
    while count.is_none_or(|n| printed < n) {
        let line = client.read_line()?;
        let sample: TelemetryLine = serde_json::from_str(&line)
            .map_err(|e| format!("invalid telemetry line from ehsd: {e}"))?;
        if json {
            writeln!(out, "{}", printable_json(&line))?;
        } else {
            writeln!(out, "{}", human::telemetry_row(&sample))?;
        }
        out.flush()?;
        printed += 1;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(args: &[&str]) -> Cli {
        Cli::try_parse_from(std::iter::once("ehsctl").chain(args.iter().copied())).unwrap()
    }

    #[test]
    fn command_lines_are_wire_requests() {
        assert_eq!(parse(&["estop"]).command, Request::Estop);
        assert_eq!(
            parse(&["start"]).command,
            Request::Start { trajectory: None }
        );
        assert_eq!(
            parse(&["start", "excitation", "--json"]).command,
            Request::Start {
                trajectory: Some("excitation".into())
            }
        );
        assert_eq!(
            parse(&["telemetry", "--rate", "1000", "--count", "3"]).command,
            Request::Telemetry {
                rate_hz: Some(1000),
                joint: None,
            }
        );
        assert_eq!(
            parse(&["telemetry", "--joint", "right"]).command,
            Request::Telemetry {
                rate_hz: None,
                joint: Some("right".into()),
            }
        );
        assert_eq!(parse(&["telemetry", "--count", "3"]).count, Some(3));
        assert_eq!(
            parse(&["telemetry"]).command,
            Request::Telemetry {
                rate_hz: None,
                joint: None
            }
        );
    }

    #[test]
    fn a_csv_file_is_uploaded_and_a_name_sent_as_is() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("walk.csv");
        std::fs::write(&file, "time_s,angle_rad\n0,0\n1,0.1\n").unwrap();
        let file = file.to_str().unwrap().to_owned();
        let start = plan(&Request::Start {
            trajectory: Some(file.clone()),
        })
        .unwrap();
        assert!(matches!(&start[0], Request::UploadTrajectory { name, .. } if *name == file));
        assert_eq!(start[1], Request::Start { trajectory: None });
        let select = plan(&Request::Trajectory {
            name: file,
            joint: None,
        })
        .unwrap();
        assert!(matches!(select[..], [Request::UploadTrajectory { .. }]));
        let gait = Request::Trajectory {
            name: "gait".into(),
            joint: None,
        };
        assert_eq!(plan(&gait).unwrap(), [gait]);
    }

    #[test]
    fn out_of_range_options_and_the_upload_request_are_usage_errors() {
        for args in [
            &["ehsctl", "telemetry", "--rate", "0"][..],
            &["ehsctl", "telemetry", "--rate", "1001"],
            &["ehsctl", "telemetry", "--count", "0"],
            &["ehsctl", "trajectory"],
            &["ehsctl", "launch"],
            &["ehsctl", "upload-trajectory", "x", "y"],
        ] {
            assert!(Cli::try_parse_from(args).is_err(), "{args:?}");
        }
    }
}
