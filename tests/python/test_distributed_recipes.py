"""The recipes of docs/distributed.md, run as their schedulers would run them: the SLURM array script
once per array task (SLURM_ARRAY_* set as SLURM sets them), the Kubernetes Indexed Job's container
command once per completion index (JOB_COMPLETION_INDEX set, /data mapped to a temporary folder),
and the Ray script on a local cluster. Together each must write exactly the frames of one
`cutrace render --frames` run, byte for byte."""

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

import cutrace
from cutrace.__main__ import executable

REPO = Path(__file__).resolve().parents[2]
EXAMPLES = REPO / "examples" / "distributed"
SIZE = ["--width", "24", "--height", "16"]

CUBE_OBJ = """v -1 -1 -1\nv 1 -1 -1\nv 1 1 -1\nv -1 1 -1\nv -1 -1 1\nv 1 -1 1\nv 1 1 1\nv -1 1 1
f 1 3 2\nf 1 4 3\nf 5 6 7\nf 5 7 8\nf 1 2 6\nf 1 6 5\nf 4 8 7\nf 4 7 3\nf 1 5 8\nf 1 8 4\nf 2 3 7\nf 2 7 6
"""


def write_cameras(folder: Path, n: int = 5) -> Path:
    cams = [{"eye": [0.4 * i - 0.8, 0.3, 3.5], "target": [0, 0, 0], "vfov": 40 + i} for i in range(n)]
    cams[1]["light"] = [0.5, 2.0, 2.0]
    path = folder / "cameras.json"
    path.write_text(json.dumps(cams))
    return path


def one_run(scene: str, cameras: Path, folder: Path, size=tuple(SIZE)) -> dict:
    """The reference: every frame by one `cutrace render --frames` process."""
    folder.mkdir()
    subprocess.run([str(executable()), "render", scene, "--frames", str(cameras), "-q", "-o",
                    str(folder / "frame_%05d.exr"), *size], check=True)
    return {p.name: p.read_bytes() for p in folder.iterdir()}


def frames_in(folder: Path) -> dict:
    return {p.name: p.read_bytes() for p in folder.iterdir()}


def test_slurm_array_tasks_together_make_one_run(tmp_path):
    script = EXAMPLES / "slurm_render_frames.sh"
    assert "#SBATCH --array=" in script.read_text()
    cams = write_cameras(tmp_path)
    want = one_run("demo", cams, tmp_path / "ref")
    out = tmp_path / "frames"
    # an array --array=10-12: ids 10, 11, 12, MIN 10, COUNT 3
    for task in (10, 11, 12):
        env = dict(os.environ, SLURM_ARRAY_TASK_ID=str(task), SLURM_ARRAY_TASK_MIN="10", SLURM_ARRAY_TASK_MAX="12",
                   SLURM_ARRAY_TASK_COUNT="3", SCENE="demo", CAMERAS=str(cams), OUT=str(out), CUTRACE=str(executable()))
        subprocess.run(["bash", str(script), *SIZE], env=env, check=True)
    assert frames_in(out) == want
    assert len(want) == 5
    # a requeued task finds its frames done and renders nothing
    (out / "frame_00004.exr").unlink()
    env["SLURM_ARRAY_TASK_ID"] = "11"  # frames 1 and 4
    subprocess.run(["bash", str(script), *SIZE], env=env, check=True)
    assert frames_in(out) == want


def test_kubernetes_indexed_job_pods_together_make_one_run(tmp_path):
    job = yaml.safe_load((EXAMPLES / "k8s_render_frames.yaml").read_text())
    spec = job["spec"]
    assert job["kind"] == "Job" and spec["completionMode"] == "Indexed"
    n = spec["completions"]
    command = spec["template"]["spec"]["containers"][0]["command"]
    assert f"auto/{n}" in command, "the shard count in the command must equal completions"
    data = tmp_path / "data"
    (data / "frames").mkdir(parents=True)
    (data / "scene.obj").write_text(CUBE_OBJ)
    cams = write_cameras(data, n=7)
    assert cams == data / "cameras.json"
    subprocess.run([str(executable()), "build", str(data / "scene.obj"), "-q", "-o", str(data / "scene.ctstruct")], check=True)
    want = one_run(str(data / "scene.obj"), cams, tmp_path / "ref")
    mapped = [str(executable()) if c == "cutrace" else c.replace("/data", str(data)) for c in command]
    for index in range(n):
        subprocess.run(mapped + SIZE, env=dict(os.environ, JOB_COMPLETION_INDEX=str(index)), check=True)
    assert frames_in(data / "frames") == want
    assert len(want) == 7


def test_ray_script_on_a_local_cluster_matches_one_run(tmp_path):
    cams = write_cameras(tmp_path)
    want = one_run("demo", cams, tmp_path / "ref")
    out = tmp_path / "ray"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(Path(cutrace.__file__).parents[1]),
                                                       os.environ.get("PYTHONPATH", "")]))
    subprocess.run([sys.executable, str(EXAMPLES / "ray_render_frames.py"), "demo", str(cams),
                    str(out / "frame_%05d.exr"), "24x16"], env=env, check=True, timeout=600)
    assert frames_in(out) == want


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_ray_script_on_a_started_cluster_matches_one_run(tmp_path):
    """The cluster recipe: `ray start --head` on this node, then the script with RAY_ADDRESS (a
    one-node cluster: what differs from the local case is only how the driver finds the cluster).
    The head's environment must let its workers import cutrace (installed, or PYTHONPATH)."""
    cams = write_cameras(tmp_path)
    want = one_run("demo", cams, tmp_path / "ref")
    port = free_port()
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(Path(cutrace.__file__).parents[1]),
                                                       os.environ.get("PYTHONPATH", "")]))
    # a short temporary folder: Ray's socket paths inside it must stay under the 107 bytes of a Unix socket
    temp = tempfile.mkdtemp(prefix="ctray")
    log = open(tmp_path / "head.log", "w")
    # --block keeps the head in a process group of its own: ended below by its id, nothing else touched
    head = subprocess.Popen(["ray", "start", "--head", "--block", f"--port={port}", "--num-cpus=2",
                             "--include-dashboard=false", "--disable-usage-stats", f"--temp-dir={temp}",
                             "--object-store-memory=100000000"],
                            env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        for _ in range(120):  # the head takes a few seconds to listen
            assert head.poll() is None, "ray start --head exited: " + (tmp_path / "head.log").read_text()[-2000:]
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", port)) == 0:
                    break
            time.sleep(0.5)
        time.sleep(3)  # the head's other services start after its control store listens
        out = tmp_path / "frames"
        run = subprocess.run([sys.executable, str(EXAMPLES / "ray_render_frames.py"), "demo", str(cams),
                              str(out / "frame_%05d.exr"), "24x16"], env=dict(env, RAY_ADDRESS=f"127.0.0.1:{port}"),
                             capture_output=True, text=True, timeout=300)
        assert run.returncode == 0, run.stderr[-2000:]
        assert frames_in(out) == want
    finally:
        if head.poll() is None:
            os.killpg(head.pid, signal.SIGTERM)
            try:
                head.wait(timeout=60)
            except subprocess.TimeoutExpired:
                os.killpg(head.pid, signal.SIGKILL)
        log.close()
        shutil.rmtree(temp, ignore_errors=True)


def test_readme_ray_example_runs_as_written(tmp_path):
    """The README's two lines, run in a folder holding a scene.obj and a cameras.json."""
    readme = (REPO / "README.md").read_text()
    section = readme[readme.index("## Beyond one machine"):]
    code = section[section.index("```python\n") + len("```python\n"):]
    code = code[:code.index("```")]
    assert len(code.strip().splitlines()) == 2 and "ray.init()" in code
    (tmp_path / "scene.obj").write_text(CUBE_OBJ)
    cams = write_cameras(tmp_path)
    want = one_run(str(tmp_path / "scene.obj"), cams, tmp_path / "ref", size=())  # the default 640x480
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(Path(cutrace.__file__).parents[1]),
                                                       os.environ.get("PYTHONPATH", "")]))
    subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, check=True, timeout=600)
    assert frames_in(tmp_path / "out") == want
