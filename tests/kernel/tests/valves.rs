//! The gpio-cdev valve bank on gpio-sim lines: every line driven and read back, the K1/K2
//! interlock, lines by name, clear errors for a missing or busy line, the shutdown values after a
//! normal drop, a panic and a sensor fault, and what the lines do when the process is SIGKILLed.

use std::io::{BufRead, BufReader};
use std::process::Stdio;
use std::time::{Duration, Instant};

use gpio_cdev::{Chip, LineRequestFlags};
use softfinger::hw::gpio_valves::{FingerValveLines, GpioValveBank, LineId, release_held_lines};
use softfinger::interface::ValveCommand;
use softfinger::interface::{EmergencyStop, ValveBank};

use softfinger_tests::kernel::devices::{GPIO_CHIP, SimLine, sim_lines};
use softfinger_tests::kernel::{five_fingers, helper};

fn values(lines: &[SimLine]) -> Vec<u8> {
    lines.iter().map(SimLine::value).collect()
}

#[test]
fn every_valve_line_is_driven_and_read_back() {
    release_held_lines();
    let lines = sim_lines(10);
    let mut bank = GpioValveBank::open(&five_fingers(), ValveCommand::Vent, "kernel-test").unwrap();
    assert_eq!(values(&lines), [0, 1, 0, 1, 0, 1, 0, 1, 0, 1], "requested at the shutdown values: vented");
    for finger in 0..5 {
        for command in [ValveCommand::Fill, ValveCommand::Hold, ValveCommand::Vent] {
            let mut commands = [ValveCommand::Hold; 5];
            commands[finger] = command;
            bank.write(&commands).unwrap();
            let mut expected = [0u8; 10];
            expected[2 * finger] = command.k1().into();
            expected[2 * finger + 1] = command.k2().into();
            assert_eq!(values(&lines), expected, "finger {finger} {command:?}");
            assert_eq!(bank.shadow(finger), Some((expected[2 * finger], expected[2 * finger + 1])));
        }
    }
    drop(bank);
    release_held_lines();
}

#[test]
fn the_interlock_holds_on_the_lines() {
    release_held_lines();
    let lines = sim_lines(10);
    let mut bank = GpioValveBank::open(&five_fingers(), ValveCommand::Vent, "kernel-test").unwrap();
    let all = [ValveCommand::Hold, ValveCommand::Fill, ValveCommand::Vent];
    // Every finger through every transition, Fill → Vent and Vent → Fill directly among them.
    let mut state = 12345u64;
    for _ in 0..3000 {
        let mut commands = [ValveCommand::Hold; 5];
        for c in &mut commands {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            *c = all[(state >> 33) as usize % 3];
        }
        bank.write(&commands).unwrap();
        let v = values(&lines);
        for f in 0..5 {
            assert!(v[2 * f] + v[2 * f + 1] <= 1, "finger {f}: K1 and K2 both open: {v:?}");
        }
    }
    drop(bank);
    release_held_lines();

    // A line can be one valve only.
    let mut shared = five_fingers();
    shared[1].k1 = LineId::Offset(1);
    let error = GpioValveBank::open(&shared, ValveCommand::Vent, "kernel-test").err().expect("refused").to_string();
    assert!(
        error.contains("finger index K1") && error.contains("line 1") && error.contains("another valve"),
        "{error}"
    );
}

#[test]
fn lines_are_found_by_name_and_missing_or_busy_lines_are_named() {
    release_held_lines();
    let lines = sim_lines(10);
    let by_name = [FingerValveLines {
        finger: "thumb".into(),
        chip: "gpiochip0".into(),
        k1: LineId::Name("valve6".into()),
        k2: LineId::Name("valve7".into()),
    }];
    let mut bank = GpioValveBank::open(&by_name, ValveCommand::Vent, "kernel-test").unwrap();
    bank.write(&[ValveCommand::Fill]).unwrap();
    assert_eq!((lines[6].value(), lines[7].value()), (1, 0));
    drop(bank);
    release_held_lines();

    let mut missing = five_fingers();
    missing[2].k2 = LineId::Offset(40);
    let error = GpioValveBank::open(&missing, ValveCommand::Vent, "kernel-test").err().expect("no line 40").to_string();
    assert!(error.contains("finger middle K2") && error.contains("/dev/gpiochip0 has no line 40"), "{error}");

    missing = five_fingers();
    missing[0].k1 = LineId::Name("no-such-line".into());
    let error =
        GpioValveBank::open(&missing, ValveCommand::Vent, "kernel-test").err().expect("no such name").to_string();
    assert!(error.contains("no line named \"no-such-line\""), "{error}");

    missing = five_fingers();
    missing[4].chip = "/dev/gpiochip7".into();
    let error = GpioValveBank::open(&missing, ValveCommand::Vent, "kernel-test").err().expect("no chip 7").to_string();
    assert!(
        error.contains("finger little") && error.contains("/dev/gpiochip7") && error.contains("gpiochip0"),
        "{error}"
    );

    // Line 3 held by another consumer.
    let mut chip = Chip::new(GPIO_CHIP).unwrap();
    let other = chip.get_line(3).unwrap().request(LineRequestFlags::OUTPUT, 0, "someone-else").unwrap();
    let error =
        GpioValveBank::open(&five_fingers(), ValveCommand::Vent, "kernel-test").err().expect("busy").to_string();
    assert!(error.contains("finger index K2") && error.contains("busy") && error.contains("someone-else"), "{error}");
    drop(other);
}

#[test]
fn a_dropped_bank_holds_the_shutdown_values_until_released() {
    release_held_lines();
    let lines = sim_lines(10);
    let mut bank = GpioValveBank::open(&five_fingers(), ValveCommand::Vent, "kernel-test").unwrap();
    bank.write(&[ValveCommand::Fill; 5]).unwrap();
    assert_eq!(values(&lines), [1, 0, 1, 0, 1, 0, 1, 0, 1, 0]);
    drop(bank);
    assert_eq!(values(&lines), [0, 1, 0, 1, 0, 1, 0, 1, 0, 1], "vented at the drop, and held");
    release_held_lines();
    assert_eq!(values(&lines), [0; 10], "released: gpio-sim returns a line to its pull (down)");

    // Shutdown values "closed": both valves off.
    let mut bank = GpioValveBank::open(&five_fingers(), ValveCommand::Hold, "kernel-test").unwrap();
    bank.write(&[ValveCommand::Vent; 5]).unwrap();
    drop(bank);
    assert_eq!(values(&lines), [0; 10]);
    release_held_lines();
}

#[test]
fn the_emergency_stop_writes_the_shutdown_values_from_another_thread() {
    release_held_lines();
    let lines = sim_lines(10);
    let mut bank = GpioValveBank::open(&five_fingers(), ValveCommand::Vent, "kernel-test").unwrap();
    bank.write(&[ValveCommand::Fill; 5]).unwrap();
    let emergency = bank.emergency_stop();
    // The supervisor's thread, while the loop (here: this thread, holding the bank) stands still.
    std::thread::spawn(move || emergency.stop_valves()).join().unwrap();
    assert_eq!(values(&lines), [0, 1, 0, 1, 0, 1, 0, 1, 0, 1], "every finger vented on its lines");
    bank.write(&[ValveCommand::Hold; 5]).unwrap();
    assert_eq!(values(&lines), [0; 10], "the loop's next write takes the lines back");
    drop(bank);
    release_held_lines();
}

#[test]
fn a_panic_in_the_loop_thread_leaves_the_shutdown_values() {
    release_held_lines();
    let lines = sim_lines(10);
    let loop_thread = std::thread::spawn(|| {
        let mut bank = GpioValveBank::open(&five_fingers(), ValveCommand::Vent, "kernel-test").unwrap();
        bank.write(&[ValveCommand::Fill; 5]).unwrap();
        panic!("a bug in the loop, K1 open on every finger");
    });
    assert!(loop_thread.join().is_err(), "the thread panicked");
    assert_eq!(values(&lines), [0, 1, 0, 1, 0, 1, 0, 1, 0, 1], "unwinding wrote the shutdown values");
    release_held_lines();
}

#[test]
fn sigkill_releases_the_lines() {
    release_held_lines();
    let lines = sim_lines(10);
    let mut child = helper("kernel-lines-held").stderr(Stdio::null()).spawn().unwrap();
    let mut out = BufReader::new(child.stdout.take().unwrap());
    let mut line = String::new();
    while !line.contains("ready") {
        line.clear();
        assert!(out.read_line(&mut line).unwrap() > 0, "the helper died before it was ready");
    }
    assert_eq!(values(&lines), [1, 0, 1, 0, 1, 0, 1, 0, 1, 0], "every K1 open");
    let killed = Instant::now();
    child.kill().unwrap();
    let mut released_after = None;
    while killed.elapsed() < Duration::from_secs(5) {
        if values(&lines).iter().all(|&v| v == 0) {
            released_after = Some(killed.elapsed());
            break;
        }
    }
    let _ = child.wait();
    let after = released_after.expect("the kernel released the lines after the SIGKILL");
    println!("FIGURE sigkill: lines released {} us after the kill, every line at its pull (0)", after.as_micros());
    // Released means free: the lines can be requested again at once.
    let bank = GpioValveBank::open(&five_fingers(), ValveCommand::Vent, "kernel-test").unwrap();
    drop(bank);
    release_held_lines();
}
