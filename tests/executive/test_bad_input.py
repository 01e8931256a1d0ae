"""Bad input from the command line and from files: one line on stderr and exit 2, before anything is built or moves.

Each case is one of the reproductions of the reliability issue (or its neighbour); the instruction-line
reproductions are at the end, through a real `executive run` on stdin.
"""
from __future__ import annotations

import json
import subprocess

import pytest
import torch

from executive.cli import build_parser, main
from tests.executive.test_channels import click_for, run_args

TREE = """<root BTCPP_format="4"><BehaviorTree ID="A">{body}</BehaviorTree></root>"""


def exit_and_stderr(argv, capsys) -> tuple[int, list[str]]:
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse refuses a value by exiting
        code = exc.code
    return code, capsys.readouterr().err.splitlines()


@pytest.mark.parametrize("argv, says", [
    (["run", "--tick-hz", "nan"], "--tick-hz: must be a finite number in [1, 1000], got nan"),
    (["run", "--tick-hz", "inf"], "got inf"),
    (["run", "--tick-hz", "1e-9"], "got 1e-9"),
    (["run", "--camera-size", "0", "0"], "--camera-size: must be 64..4096, got 0"),
    (["run", "--seed", "-1"], "--seed: must be 0..4294967295, got -1"),
    (["run", "--listen", "0.0.0.0:0"], "give a shared secret with --token-file FILE"),
    (["run", "--token-file", "/nonexistent/token", "--listen", "127.0.0.1:0"], "cannot read it"),
    (["run", "--idle-timeout", "0", "--listen", "127.0.0.1:0"], "--idle-timeout: must be a finite number"),
    (["eval", "--trials", "0"], "--trials: must be 1..1000000000, got 0"),
    (["eval", "--seed", "99999999999"], "--seed: must be 0..4294967295"),
    (["scene", "--seed", "-3", "--out", "x"], "--seed: must be 0..4294967295, got -3"),
    (["train-grasp-net", "--data", "x", "--lr", "nan"], "--lr: must be a finite number in (0, 10]"),
    (["train-grasp-net", "--data", "x", "--scale-jitter", "0.9"], "--scale-jitter: must be a finite number in [0, 0.5]"),
    (["train-grasp-net", "--data", "x", "--out", "w.pt", "--init", "/nonexistent/w.pt"],
     "--init /nonexistent/w.pt: no such weights file"),
    (["train-grasp-net", "--data", "x", "--out", "w.pt", "--extra-data", "/nonexistent/set"],
     "--extra-data /nonexistent/set: no train/ folder there"),
])
def test_bad_command_line_values_get_one_line_and_exit_2(argv, says, capsys):
    code, err = exit_and_stderr(argv, capsys)
    assert code == 2 and len(err) == 1 and says in err[0], err


def test_an_events_path_that_is_a_folder_is_refused_before_the_stack_is_built(tmp_path, capsys):
    code, err = exit_and_stderr(["run", "--events", str(tmp_path)], capsys)
    assert code == 2 and err == [f"executive run: error: --events {tmp_path}: cannot write the event log there (Is a directory)"]


TRAINING_COMMANDS = [
    ["train-grasp-net", "--data", "x"],
    ["train-detector", "--data", "x"],
    ["prune-detector", "--weights", "w", "--data", "x", "--out", "o"],
]


def test_the_training_commands_train_on_the_cpu_unless_told_and_take_any_cuda_index():
    parser = build_parser()
    for command in TRAINING_COMMANDS:
        assert parser.parse_args(command).device == "cpu"
        assert parser.parse_args([*command, "--device", "cpu"]).device == "cpu"
        assert parser.parse_args([*command, "--device", "cuda"]).device == "cuda"
        assert parser.parse_args([*command, "--device", "cuda:01"]).device == "cuda:1"


@pytest.mark.parametrize("command", TRAINING_COMMANDS, ids=lambda c: c[0])
@pytest.mark.parametrize("value", ["tpu", "cuda:x", "cuda:", "CPU"])
def test_a_device_that_is_not_cpu_or_cuda_gets_one_line_and_exit_2(command, value, capsys):
    code, err = exit_and_stderr([*command, "--device", value], capsys)
    assert code == 2 and len(err) == 1 and f"--device: expected cpu, cuda or cuda:N, got {value!r}" in err[0], err


@pytest.mark.skipif(torch.cuda.is_available(), reason="the refusal is that of a machine without a CUDA GPU")
@pytest.mark.parametrize("device", ["cuda", "cuda:7"])
def test_cuda_without_a_gpu_is_refused_in_one_line_before_any_data_is_read_or_written(tmp_path, device, capsys):
    commands = [
        ["train-grasp-net", "--data", str(tmp_path / "grasp"), "--generate", "10", "--out", str(tmp_path / "g.pt")],
        ["train-detector", "--data", str(tmp_path / "detector"), "--generate", "10", "--out", str(tmp_path / "d.pt")],
        ["prune-detector", "--weights", str(tmp_path / "d.pt"), "--data", str(tmp_path / "detector"),
         "--out", str(tmp_path / "p.pt")],
    ]
    for argv in commands:
        code, err = exit_and_stderr([*argv, "--device", device], capsys)
        assert code == 2 and len(err) == 1, err
        assert err[0].startswith(f"executive {argv[0]}: error: --device {device}: no CUDA GPU is visible to torch"), err
        assert "drop --device" in err[0]
        if torch.version.cuda is None:
            assert "is the CPU build" in err[0] and "install a CUDA build of torch" in err[0]
    assert not any(tmp_path.iterdir())


@pytest.mark.skipif(not 0 < torch.cuda.device_count() < 8, reason="needs a CUDA GPU and fewer than 8")
def test_a_cuda_index_past_the_visible_gpus_gets_one_line_and_exit_2(tmp_path, capsys):
    count = torch.cuda.device_count()
    code, err = exit_and_stderr(["train-detector", "--data", str(tmp_path / "d"), "--generate", "10", "--device", "cuda:7"],
                                capsys)
    assert code == 2 and len(err) == 1 and f"--device cuda:7: torch sees {count} CUDA GPU" in err[0], err
    assert f"(cuda:0..cuda:{count - 1})" in err[0] and not any(tmp_path.iterdir())


@pytest.mark.parametrize("body, says", [
    ('<Sequence>&x;<OpenGripper/></Sequence>', ":1: a DOCTYPE is not allowed in a tree file"),
    ("<Sequence>" * 1500 + "<OpenGripper/>" + "</Sequence>" * 1500, ":1: elements nested deeper than 64 levels"),
    ('<GraspVerify settle_s="nan"/>', "GraspVerify: input port 'settle_s' must be 0..30, got 'nan'"),
    ('<BoundedRetry attempts="1000000000" reason="{reason}"><OpenGripper/></BoundedRetry>',
     "BoundedRetry: attribute 'attempts' must be 1..20, got '1000000000'"),
    ('<Timeout msec="1e400"><OpenGripper/></Timeout>', "Timeout: attribute 'msec' expects int, got '1e400'"),
])
def test_bad_tree_files_get_file_line_and_exit_2(tmp_path, body, says, capsys):
    path = tmp_path / "tree.xml"
    doctype = '<!DOCTYPE root [<!ENTITY x SYSTEM "file:///etc/passwd">]>' if "&x;" in body else ""
    path.write_text(doctype + TREE.format(body=body))
    code, err = exit_and_stderr(["show", str(path)], capsys)
    assert code == 2 and len(err) == 1 and err[0].startswith(f"executive show: error: {path}:") and says in err[0], err


@pytest.mark.parametrize("data, says", [
    (b'{"objects": ' + b"[" * 100_000 + b"]" * 100_000 + b"}", "JSON nested too deeply to be a scene file"),
    (b'{"objects": [{"category": "box", "position": [0.0, -0.45]}], "\xff": 1}', "not UTF-8 text (byte 62)"),
    (b'{"objects": [{"category": "box", "position": [0.0, -0.45]}], "seeed": 1}', "unknown key 'seeed' (did you mean 'seed'?)"),
])
def test_bad_scene_files_get_one_line_and_exit_2(tmp_path, data, says, capsys):
    path = tmp_path / "scene.json"
    path.write_bytes(data)
    code, err = exit_and_stderr(["scene", "--scene", str(path), "--out", str(tmp_path / "out")], capsys)
    assert code == 2 and len(err) == 1 and str(path) in err[0] and says in err[0], err


def test_lines_that_used_to_end_the_executive_each_get_one_ack_and_the_grasp_its_result(reference_weights):
    """The issue's stdin reproductions, in one run: a 1 020-byte nested line, an id of 400 digits, lines after quit."""
    click = click_for("single", 2)
    lines = [click, '{"a":' + "[" * 1015, '{"op":"cancel","id":1' + "0" * 400 + "}", "quit", "status", "grasp lemon"]
    done = subprocess.run(run_args(), input="\n".join(lines) + "\n", capture_output=True, text=True, timeout=300)
    assert done.returncode == 0 and "Traceback" not in done.stderr, done.stderr
    replies = [json.loads(line) for line in done.stdout.splitlines() if '"event":"ack"' in line or '"event":"result"' in line]
    acks = [r for r in replies if r["event"] == "ack"]
    assert [(a["accepted"], a.get("reason")) for a in acks] == [
        (True, None), (False, "malformed"), (False, "malformed"), (True, None), (False, "after_quit"), (False, "after_quit")]
    (result,) = [r for r in replies if r["event"] == "result"]
    assert result["id"] == acks[0]["id"] and result["success"], result


@pytest.fixture
def reference_weights():
    from tests.executive.conftest import REFERENCE_WEIGHTS

    if not REFERENCE_WEIGHTS.is_file():
        pytest.skip(f"reference grasp network weights absent at {REFERENCE_WEIGHTS}")
