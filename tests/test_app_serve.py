"""`tumbler serve` on bad input: every user-fixable problem is one clear message and exit 2."""
import argparse
import shutil
import socket

import pytest

from conftest import free_port
from tumbler_app.app import add_serve_args, run_serve


def parse(*argv):
    parser = argparse.ArgumentParser()
    add_serve_args(parser)
    return parser.parse_args(list(argv))


def serve(capsys, *argv):
    code = run_serve(parse(*argv))
    return code, capsys.readouterr().err


def test_defaults_bind_localhost_only():
    args = parse()
    assert (args.host, args.port, str(args.checkpoints), args.mode, args.terrain) == \
        ("127.0.0.1", 8080, "checkpoints", "hind", "plane")
    assert (args.rerun, str(args.rrd), args.max_seconds) == ("file", "runs/serve.rrd", None)


def test_missing_checkpoint_names_the_file_and_how_to_train_it(capsys, tmp_path, untrained_checkpoints):
    code, err = serve(capsys, "--checkpoints", str(tmp_path / "nowhere"), "--port", str(free_port()), "--rerun", "off")
    assert code == 2 and "nowhere" in err and "tumbler train --mode hind" in err
    code, err = serve(capsys, "--checkpoints", str(untrained_checkpoints), "--mode", "front",
                      "--port", str(free_port()), "--rerun", "off")
    assert code == 2 and "front.pt" in err and "tumbler train --mode front" in err


def test_corrupt_checkpoint_is_refused_with_its_name(capsys, tmp_path):
    (tmp_path / "hind.pt").write_bytes(b"this is not a torch file")
    code, err = serve(capsys, "--checkpoints", str(tmp_path), "--port", str(free_port()), "--rerun", "off")
    assert code == 2 and "hind.pt" in err and "could not be loaded" in err


def test_wrong_mode_in_file_is_refused(capsys, tmp_path, untrained_checkpoints):
    shutil.copy(untrained_checkpoints / "quad.pt", tmp_path / "hind.pt")
    code, err = serve(capsys, "--checkpoints", str(tmp_path), "--port", str(free_port()), "--rerun", "off")
    assert code == 2 and "'quad' policy" in err


def test_port_in_use_is_an_error_not_a_silent_move(capsys, untrained_checkpoints):
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        code, err = serve(capsys, "--checkpoints", str(untrained_checkpoints), "--port", str(port), "--rerun", "off")
    assert code == 2 and f"port {port}" in err and "in use" in err


def test_port_taken_after_the_check_is_still_caught(untrained_checkpoints):
    from tumbler_app.app.app import PortInUse, TumblerApp
    from tumbler_app.app.policies import load_all

    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        with pytest.raises(PortInUse):
            TumblerApp(load_all(untrained_checkpoints), "hind", "plane", port=busy.getsockname()[1])


def test_unwritable_rrd_path(capsys, tmp_path, untrained_checkpoints):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    code, err = serve(capsys, "--checkpoints", str(untrained_checkpoints), "--port", str(free_port()),
                      "--rrd", str(blocker / "serve.rrd"))
    assert code == 2 and "Rerun recording" in err and str(blocker) in err
    code, err = serve(capsys, "--checkpoints", str(untrained_checkpoints), "--port", str(free_port()),
                      "--rrd", str(tmp_path))
    assert code == 2 and "is a folder" in err


def test_serves_for_max_seconds_and_writes_the_recording(capsys, tmp_path, untrained_checkpoints):
    rrd = tmp_path / "out" / "serve.rrd"
    code = run_serve(parse("--checkpoints", str(untrained_checkpoints), "--port", str(free_port()),
                           "--rrd", str(rrd), "--max-seconds", "1.0"))
    out = capsys.readouterr().out
    assert code == 0
    assert "open http://127.0.0.1:" in out
    assert rrd.is_file() and rrd.stat().st_size > 0


def test_a_host_beyond_loopback_warns_that_anyone_can_drive(capsys, tmp_path, untrained_checkpoints):
    from tumbler_app.app.serve import _is_loopback
    assert _is_loopback("127.0.0.1") and _is_loopback("::1") and _is_loopback("localhost")
    assert not _is_loopback("0.0.0.0") and not _is_loopback("192.0.2.7") and not _is_loopback("myhost")
    code = run_serve(parse("--checkpoints", str(untrained_checkpoints), "--host", "0.0.0.0", "--port",
                           str(free_port()), "--rerun", "off", "--max-seconds", "0.5"))
    err = capsys.readouterr().err
    assert code == 0 and "anyone who can reach this port can drive the robot" in err
    code = run_serve(parse("--checkpoints", str(untrained_checkpoints), "--port", str(free_port()),
                           "--rerun", "off", "--max-seconds", "0.5"))
    assert code == 0 and "anyone who can reach" not in capsys.readouterr().err


def test_a_speed_that_is_not_offered_is_refused(capsys, untrained_checkpoints):
    code = run_serve(parse("--checkpoints", str(untrained_checkpoints), "--speed", "3", "--port", str(free_port())))
    assert code == 2 and "--speed 3 is not offered" in capsys.readouterr().err
