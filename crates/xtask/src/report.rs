//! Parses libtest output framed by the runner's marker lines into per-test
//! results and a summary.
//!
//! Framing (printed by the guest's init script, or synthesised on the host):
//! `EHS-VCAN BEGIN <binary>`, the binary's output, `EHS-VCAN END <binary> <exit code>`,
//! then `EHS-VCAN DONE` after the last binary; `EHS-VCAN FATAL <reason>` aborts.

/// Prefix of every marker line.
pub const MARKER: &str = "EHS-VCAN";

/// What happened to one test.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    Passed,
    Failed,
    /// `#[ignore]`d: not allowed in the vcan suite, counted as a failure.
    Ignored,
}

/// One line of interest, as reported back to the caller for live printing.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Event {
    Test { name: String, outcome: Outcome },
    Fatal(String),
}

/// Results of one test binary.
#[derive(Debug, Default)]
struct Binary {
    name: String,
    announced: Option<usize>,
    results: Vec<(String, Outcome)>,
    exit_code: Option<i32>,
    output: Vec<String>,
}

/// Accumulates the results of a run, line by line.
#[derive(Debug, Default)]
pub struct Report {
    binaries: Vec<Binary>,
    current: Option<Binary>,
    fatal: Option<String>,
    done: bool,
}

impl Report {
    /// Feeds one line of output (a trailing `\r` from a serial console is ignored).
    pub fn line(&mut self, line: &str) -> Option<Event> {
        let line = line.trim_end_matches('\r');
        if let Some(marker) = line
            .strip_prefix(MARKER)
            .and_then(|rest| rest.strip_prefix(' '))
        {
            return self.marker(marker);
        }
        let binary = self.current.as_mut()?;
        binary.output.push(line.to_owned());
        if let Some(count) = line
            .strip_prefix("running ")
            .and_then(|rest| rest.strip_suffix(" tests").or(rest.strip_suffix(" test")))
            .and_then(|count| count.parse().ok())
        {
            binary.announced = Some(count);
            return None;
        }
        let (test, outcome) = parse_result_line(line)?;
        let name = format!("{}::{test}", binary.name);
        binary.results.push((name.clone(), outcome));
        Some(Event::Test { name, outcome })
    }

    fn marker(&mut self, marker: &str) -> Option<Event> {
        let (word, rest) = marker.split_once(' ').unwrap_or((marker, ""));
        match word {
            "BEGIN" => {
                self.finish_current();
                self.current = Some(Binary {
                    name: rest.to_owned(),
                    ..Binary::default()
                });
            }
            "END" => {
                if let Some(binary) = self.current.as_mut() {
                    binary.exit_code = rest.rsplit(' ').next().and_then(|code| code.parse().ok());
                }
                self.finish_current();
            }
            "DONE" => {
                self.finish_current();
                self.done = true;
            }
            "FATAL" => {
                self.fatal = Some(rest.to_owned());
                return Some(Event::Fatal(rest.to_owned()));
            }
            _ => {}
        }
        None
    }

    fn finish_current(&mut self) {
        if let Some(binary) = self.current.take() {
            self.binaries.push(binary);
        }
    }

    /// True once the `DONE` marker arrived.
    pub fn is_done(&self) -> bool {
        self.done
    }

    /// The reason a `FATAL` marker gave, if any.
    pub fn fatal(&self) -> Option<&str> {
        self.fatal.as_deref()
    }

    /// Marks the end of the output (the run is over) and returns the summary.
    pub fn finish(mut self) -> VcanSummary {
        self.finish_current();
        let mut summary = VcanSummary::default();
        if let Some(reason) = &self.fatal {
            summary
                .problems
                .push(format!("the test environment failed: {reason}"));
        } else if !self.done {
            summary
                .problems
                .push("the run ended before all test binaries finished".to_owned());
        }
        for binary in &self.binaries {
            summary.check_binary(binary);
        }
        if summary.passed + summary.failed == 0 {
            summary.problems.push("no test ran".to_owned());
        }
        summary
    }
}

/// Counts and problems of a finished run.
#[derive(Debug, Default)]
pub struct VcanSummary {
    pub passed: usize,
    pub failed: usize,
    /// Everything wrong besides individual test failures.
    pub problems: Vec<String>,
    /// The full output of each binary that did not pass, for the log.
    pub failed_output: Vec<(String, Vec<String>)>,
}

impl VcanSummary {
    fn check_binary(&mut self, binary: &Binary) {
        let mut bad = false;
        for (name, outcome) in &binary.results {
            match outcome {
                Outcome::Passed => self.passed += 1,
                Outcome::Failed => {
                    self.failed += 1;
                    bad = true;
                }
                Outcome::Ignored => {
                    self.failed += 1;
                    bad = true;
                    self.problems.push(format!(
                        "{name} is #[ignore]d, which the vcan suite does not allow"
                    ));
                }
            }
        }
        match binary.exit_code {
            Some(0) => {}
            Some(code) => {
                bad = true;
                if !binary.results.iter().any(|(_, o)| *o == Outcome::Failed) {
                    self.problems.push(format!(
                        "test binary {} exited with code {code}",
                        binary.name
                    ));
                }
            }
            None => {
                bad = true;
                self.problems
                    .push(format!("test binary {} did not finish", binary.name));
            }
        }
        if let Some(announced) = binary.announced
            && announced != binary.results.len()
        {
            bad = true;
            self.problems.push(format!(
                "test binary {} announced {announced} tests but reported {}",
                binary.name,
                binary.results.len()
            ));
        }
        if bad {
            self.failed_output
                .push((binary.name.clone(), binary.output.clone()));
        }
    }

    /// Adds the counts, problems and failed output of `other` (the run of another
    /// VM boot).
    pub fn merge(&mut self, other: Self) {
        self.passed += other.passed;
        self.failed += other.failed;
        self.problems.extend(other.problems);
        self.failed_output.extend(other.failed_output);
    }

    /// True when every test passed and nothing else went wrong.
    pub fn success(&self) -> bool {
        self.failed == 0 && self.problems.is_empty()
    }
}

/// `test some::name ... ok` -> (`some::name`, Passed).
fn parse_result_line(line: &str) -> Option<(&str, Outcome)> {
    let (name, result) = line.strip_prefix("test ")?.rsplit_once(" ... ")?;
    let outcome = match result {
        "ok" => Outcome::Passed,
        "FAILED" => Outcome::Failed,
        result if result.starts_with("ignored") => Outcome::Ignored,
        _ => return None,
    };
    Some((name, outcome))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn feed(lines: &str) -> (Vec<Event>, VcanSummary) {
        let mut report = Report::default();
        let events = lines.lines().filter_map(|line| report.line(line)).collect();
        (events, report.finish())
    }

    const PASSING: &str = "\
[    1.234] some kernel line\r
EHS-VCAN BEGIN vcan\r
\r
running 2 tests\r
test ping_pong ... ok\r
test filters ... ok\r
\r
test result: ok. 2 passed; 0 failed; 0 ignored; 0 measured; 0 filtered out; finished in 0.05s\r
EHS-VCAN END vcan 0\r
EHS-VCAN DONE\r
";

    #[test]
    fn passing_run_is_a_success() {
        let (events, summary) = feed(PASSING);
        assert_eq!(
            events,
            [
                Event::Test {
                    name: "vcan::ping_pong".into(),
                    outcome: Outcome::Passed
                },
                Event::Test {
                    name: "vcan::filters".into(),
                    outcome: Outcome::Passed
                },
            ]
        );
        assert_eq!((summary.passed, summary.failed), (2, 0));
        assert!(summary.success(), "{:?}", summary.problems);
    }

    #[test]
    fn failed_test_fails_the_run_and_keeps_its_output() {
        let (_, summary) = feed(
            "EHS-VCAN BEGIN vcan\n\
             running 2 tests\n\
             test a ... ok\n\
             test b ... FAILED\n\
             ---- b stdout ----\n\
             assertion failed\n\
             EHS-VCAN END vcan 101\n\
             EHS-VCAN DONE\n",
        );
        assert_eq!((summary.passed, summary.failed), (1, 1));
        assert!(!summary.success());
        assert!(summary.problems.is_empty(), "{:?}", summary.problems);
        assert_eq!(summary.failed_output.len(), 1);
        assert!(
            summary.failed_output[0]
                .1
                .contains(&"assertion failed".to_owned())
        );
    }

    #[test]
    fn the_runs_of_several_boots_add_up_and_one_failure_fails_them_all() {
        let (_, mut summary) = feed(PASSING);
        let (_, failed) = feed(
            "EHS-VCAN BEGIN daemon\n\
             running 1 test\n\
             test sigkill ... FAILED\n\
             EHS-VCAN END daemon 101\n",
        );
        summary.merge(failed);
        assert_eq!((summary.passed, summary.failed), (2, 1));
        assert!(!summary.success());
        // The second boot never said DONE: that is reported too.
        assert_eq!(
            summary.problems,
            ["the run ended before all test binaries finished"]
        );
        assert_eq!(summary.failed_output[0].0, "daemon");
    }

    #[test]
    fn crash_without_results_is_a_problem() {
        let (_, summary) = feed(
            "EHS-VCAN BEGIN vcan\n\
             running 3 tests\n\
             test a ... ok\n\
             EHS-VCAN END vcan 139\n\
             EHS-VCAN DONE\n",
        );
        assert!(!summary.success());
        assert!(
            summary
                .problems
                .iter()
                .any(|p| p.contains("exited with code 139"))
        );
        assert!(
            summary
                .problems
                .iter()
                .any(|p| p.contains("announced 3 tests but reported 1"))
        );
    }

    #[test]
    fn missing_done_means_the_guest_died() {
        let (_, summary) = feed("EHS-VCAN BEGIN vcan\nrunning 1 test\ntest a ... ok\n");
        assert!(!summary.success());
        assert!(
            summary
                .problems
                .iter()
                .any(|p| p.contains("did not finish"))
        );
        assert!(summary.problems.iter().any(|p| p.contains("ended before")));
    }

    #[test]
    fn zero_tests_is_a_failure() {
        let (_, summary) =
            feed("EHS-VCAN BEGIN vcan\nrunning 0 tests\nEHS-VCAN END vcan 0\nEHS-VCAN DONE\n");
        assert!(!summary.success());
        assert_eq!(summary.problems, ["no test ran"]);
    }

    #[test]
    fn fatal_marker_is_reported() {
        let (events, summary) = feed("EHS-VCAN FATAL insmod can.ko failed\n");
        assert_eq!(events, [Event::Fatal("insmod can.ko failed".into())]);
        assert!(summary.problems[0].contains("insmod can.ko failed"));
    }

    #[test]
    fn ignored_tests_count_as_failures() {
        let (_, summary) = feed(
            "EHS-VCAN BEGIN vcan\nrunning 1 test\ntest a ... ignored, needs hardware\nEHS-VCAN END vcan 0\nEHS-VCAN DONE\n",
        );
        assert_eq!(summary.failed, 1);
        assert!(summary.problems[0].contains("vcan::a is #[ignore]d"));
    }

    #[test]
    fn result_lines_outside_a_binary_are_ignored() {
        let (events, _) = feed("test stray ... ok\n");
        assert!(events.is_empty());
    }
}
