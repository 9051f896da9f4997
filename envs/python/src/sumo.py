"""Python half of the `sumo/...` backends (embedded in the Rust crate, loaded as `eftb_sumo`).

One `SumoSim` is one SUMO process driven through TraCI (the pure-Python `traci`, one socket
connection per simulation, each with its own label). The Rust side (`sumo/`) owns the POMDP:
it decides each agent's next speed and lane-change request, calls `step`, and builds the
observations and rewards from the vehicle states `step` returns, with the driving crate's code.

Why TraCI and not libsumo: libsumo runs one simulation per process, and a fork (a second
simulation loaded from `simulation.saveState`) and several environments per process need several
simulations at once. TraCI costs a socket round trip per command.

The ring network is generated here with netconvert, from node and edge XML written into a
temporary folder (`_workdir`), at the first reset, once per road (lanes, length, lane width,
speed limit, vehicle types).
"""

import hashlib
import math
import os
import shutil
import socket
import subprocess
import tempfile
import time

INSTALL_HINT = (
    "SUMO is not installed in the Python venv: run scripts/setup-python.sh, which installs "
    "eclipse-sumo, traci and sumolib from requirements-python.txt"
)


class SumoMissing(RuntimeError):
    """SUMO or TraCI cannot be imported from the venv (the message says how to install them)."""


def _import_sumo():
    try:
        import sumo  # noqa: F401  (the eclipse-sumo wheel: the binaries under sumo.SUMO_HOME)
        import traci
        import traci.constants as tc
    except ImportError as e:
        raise SumoMissing(f"{INSTALL_HINT} ({e})") from None
    home = sumo.SUMO_HOME
    binaries = {}
    for name in ("sumo", "netconvert"):
        path = os.path.join(home, "bin", name)
        if not os.access(path, os.X_OK):
            raise SumoMissing(f"{INSTALL_HINT} (no executable {path})")
        binaries[name] = path
    return traci, tc, binaries


def _workdir():
    """One folder per user under the system's temporary folder: road files (one subfolder per
    distinct road, shared by every process), and per-env vehicle files, logs and fork states
    (removed when their env or process is done with them)."""
    path = os.path.join(tempfile.gettempdir(), f"eftb-sumo-{os.getuid()}")
    os.makedirs(path, exist_ok=True)
    return path


QUARTERS = 4


def _write_road(netconvert, cfg):
    """The ring as four quarter-circle edges of `length / 4` metres each (every lane gets that
    length, SUMO's `length` attribute, so positions compare across lanes as in the driving
    world), no internal junction lanes; and the vehicle types and one route per starting edge."""
    key = (
        cfg["lanes"], cfg["length"], cfg["lane_width"], cfg["speed_limit"], cfg["route_edges"],
        tuple(sorted((k, tuple(sorted(v.items()))) for k, v in cfg["types"].items())),
    )
    final = os.path.join(_workdir(), "road-" + hashlib.sha256(repr(key).encode()).hexdigest()[:20])
    if os.path.exists(os.path.join(final, "defs.rou.xml")):
        return final
    # Written aside, then renamed into place: processes building the same road never see a
    # half-written folder.
    folder = tempfile.mkdtemp(prefix="building-", dir=_workdir())
    length = cfg["length"]
    radius = length / (2 * math.pi)

    def point(deg):
        a = math.radians(deg)
        return f"{radius * math.cos(a):.4f},{radius * math.sin(a):.4f}"

    with open(os.path.join(folder, "ring.nod.xml"), "w") as f:
        f.write("<nodes>\n")
        for k in range(QUARTERS):
            x, y = point(k * 90).split(",")
            f.write(f'  <node id="n{k}" x="{x}" y="{y}"/>\n')
        f.write("</nodes>\n")
    with open(os.path.join(folder, "ring.edg.xml"), "w") as f:
        f.write("<edges>\n")
        for k in range(QUARTERS):
            shape = " ".join(point(k * 90 + 90 * j / 16) for j in range(17))
            f.write(
                f'  <edge id="e{k}" from="n{k}" to="n{(k + 1) % QUARTERS}" '
                f'numLanes="{cfg["lanes"]}" speed="{cfg["speed_limit"]!r}" '
                f'width="{cfg["lane_width"]!r}" length="{length / QUARTERS!r}" shape="{shape}"/>\n'
            )
        f.write("</edges>\n")
    net = os.path.join(folder, "ring.net.xml")
    done = subprocess.run(
        [netconvert, "--node-files", os.path.join(folder, "ring.nod.xml"),
         "--edge-files", os.path.join(folder, "ring.edg.xml"),
         "--no-internal-links", "true", "--no-turnarounds", "true",
         "--no-warnings", "true", "--output-file", net],
        capture_output=True, text=True,
    )
    if done.returncode != 0:
        raise RuntimeError(f"netconvert failed ({done.returncode}): {done.stderr.strip()}")
    with open(os.path.join(folder, "defs.rou.xml"), "w") as f:
        f.write("<routes>\n")
        for name, attrs in sorted(cfg["types"].items()):
            text = " ".join(f'{k}="{v}"' for k, v in sorted(attrs.items()))
            f.write(f'  <vType id="{name}" {text}/>\n')
        for k in range(QUARTERS):
            edges = " ".join(f"e{(k + j) % QUARTERS}" for j in range(cfg["route_edges"]))
            f.write(f'  <route id="r{k}" edges="{edges}"/>\n')
        f.write("</routes>\n")
    try:
        os.rename(folder, final)
    except OSError:
        shutil.rmtree(folder, ignore_errors=True)  # another process finished it first
    return final


def _free_port():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


_LABELS = [0]

# Per vehicle kind: (speed mode, lane-change mode). Speed mode 31 is SUMO's default (every check:
# safe speed, maximum acceleration and deceleration, right of way), FLOW's "all_checks"; lane-change
# mode 512 makes no change of its own and executes TraCI requests only where they are safe for
# the others (FLOW's "no_lc_safe"); 1621 is SUMO's default LC2013 behaviour.
SPEED_SAFE, SPEED_UNSAFE = 31, 6
LC_NONE, LC_DEFAULT = 512, 1621


class SumoSim:
    """One SUMO simulation of the ring. `cfg` (from Rust): lanes, length, lane_width,
    speed_limit, dt, route_edges, vehicle_length, types {name: vType attributes}, kinds (the
    vType name of each vehicle, agents first), agents (how many), safety (bool)."""

    def __init__(self, cfg):
        self.traci, self.tc, self.bin = _import_sumo()
        self.cfg = cfg
        self.folder = None  # the road files, written at the first reset (`_road`)
        self.conn = None
        self.proc = None
        self.label = None
        self.n = len(cfg["kinds"])
        self.ids = [f"v{i}" for i in range(self.n)]
        self.index = {v: i for i, v in enumerate(self.ids)}
        self.quarter = cfg["length"] / QUARTERS
        self.half = 0.5 * cfg["vehicle_length"]
        self.vars = None

    # ------------------------------------------------------------ process

    def _road(self):
        if self.folder is None or not os.path.exists(self.folder):
            self.folder = _write_road(self.bin["netconvert"], self.cfg)
        return self.folder

    def _args(self, seed, vehicles=None):
        c = self.cfg
        self._road()
        routes = os.path.join(self.folder, "defs.rou.xml")
        if vehicles is not None:
            routes += "," + vehicles
        return [
            "-n", os.path.join(self.folder, "ring.net.xml"),
            "-r", routes,
            "--step-length", repr(c["dt"]),
            "--seed", str(seed),
            "--no-step-log", "true", "--no-warnings", "true", "--duration-log.disable", "true",
            "--save-state.rng", "true", "--save-state.precision", "17",
            "--collision.action", "warn", "--collision.mingap-factor", "0",
            "--lanechange.duration", "0",
        ]

    def _start(self, args):
        """Start SUMO on a free port and connect; a port taken by someone else between the
        probe and SUMO's bind makes SUMO exit, and then a new port is tried (three times)."""
        for attempt in range(3):
            try:
                return self._start_on(args, _free_port())
            except RuntimeError:
                if attempt == 2:
                    raise

    def _start_on(self, args, port):
        self.close()
        cmd = [self.bin["sumo"], "--remote-port", str(port)] + args
        _LABELS[0] += 1
        self.label = f"eftb-sumo-{os.getpid()}-{_LABELS[0]}"
        # SUMO's messages go to a file (a pipe nobody reads could fill and block SUMO).
        log_path = os.path.join(_workdir(), f"{self.label}.log")
        with open(log_path, "wb") as log:
            self.proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=log)
        try:
            # One try per call (traci prints a line on each of its own retries, and redirecting
            # stdout is not thread-safe); wait up to 20 s for SUMO to open its port.
            for attempt in range(2000):
                try:
                    self.conn = self.traci.connect(
                        port=port, numRetries=0, proc=self.proc, label=self.label
                    )
                    break
                except self.traci.FatalTraCIError:
                    if attempt == 1999:
                        raise
                    time.sleep(0.01)
        except Exception as e:
            with open(log_path, errors="replace") as log:
                err = log.read().strip()
            self.close()
            raise RuntimeError(f"could not start SUMO ({' '.join(cmd)}): {e} {err}") from None

    def close(self):
        if self.conn is not None:
            try:
                self.conn.close(wait=False)
            except Exception:
                pass
            self.conn = None
        if self.proc is not None:
            if self.proc.poll() is None:
                self.proc.kill()
            try:
                self.proc.wait(timeout=5)
            except Exception:
                pass
            self.proc = None
            try:
                os.remove(os.path.join(_workdir(), f"{self.label}.log"))
            except OSError:
                pass

    def dispose(self):
        """Close the simulation and delete this environment's vehicle file (the env is dropped)."""
        self.close()
        path = getattr(self, "vehicles_path", None)
        if path is not None:
            try:
                os.remove(path)
            except OSError:
                pass

    def kill(self):
        """Kill the SUMO process (for tests of a crashed simulation)."""
        if self.proc is not None:
            self.proc.kill()
            self.proc.wait(timeout=5)

    def remove(self, i):
        """Remove vehicle `i` from the simulation (for tests of a vehicle SUMO removes)."""
        self.conn.vehicle.remove(self.ids[i])

    # ------------------------------------------------------------ episode

    def _modes(self):
        c, v = self.cfg, self.conn.vehicle
        present = set(v.getIDList())
        for i, vid in enumerate(self.ids):
            if vid not in present:
                continue
            kind = c["kinds"][i]
            if i < c["agents"]:
                v.setSpeedMode(vid, SPEED_SAFE if c["safety"] else SPEED_UNSAFE)
                v.setLaneChangeMode(vid, LC_NONE)
            elif kind == "idm":
                v.setLaneChangeMode(vid, LC_NONE)
            else:
                v.setLaneChangeMode(vid, LC_DEFAULT)

    def _subscribe(self):
        tc = self.tc
        self.vars = (tc.VAR_ROAD_ID, tc.VAR_LANE_INDEX, tc.VAR_LANEPOSITION, tc.VAR_SPEED)
        for vid in self.conn.vehicle.getIDList():
            self.conn.vehicle.subscribe(vid, self.vars)
        self.conn.simulation.subscribe(
            (tc.VAR_TELEPORT_STARTING_VEHICLES_IDS, tc.VAR_COLLIDING_VEHICLES_IDS)
        )

    def reset(self, seed, placed, v0):
        """A new episode: SUMO (re)started with `--seed seed`, the vehicles inserted where the
        driving crate's placement put them (`placed`: (lane, centre position, speed) per
        vehicle), humans' desired speeds `v0` (None for agents). Returns `read()`."""
        # The vehicles are written to a route file, departing at time 0 exactly where they were
        # placed with SUMO's insertion checks off (the driving placement keeps `min_spacing`
        # between bumpers, less than the humans' minGap), and loaded with the network.
        path = os.path.join(_workdir(), f"vehicles-{os.getpid()}-{id(self)}.rou.xml")
        self.vehicles_path = path
        length = self.cfg["length"]
        with open(path, "w") as f:
            f.write("<routes>\n")
            for i, (lane, centre, speed) in enumerate(placed):
                front = (centre + self.half) % length
                k = min(int(front // self.quarter), QUARTERS - 1)
                f.write(
                    f'  <vehicle id="{self.ids[i]}" type="{self.cfg["kinds"][i]}" route="r{k}" '
                    f'depart="0" departLane="{lane}" departPos="{front - k * self.quarter!r}" '
                    f'departSpeed="{speed!r}" insertionChecks="none"/>\n'
                )
            f.write("</routes>\n")
        args = self._args(seed, path)
        if self.conn is not None and self.proc is not None and self.proc.poll() is None:
            try:
                self.conn.load(args)
            except Exception:
                self._start(args)
        else:
            self._start(args)
        v = self.conn.vehicle
        self.conn.simulationStep()
        present = set(v.getIDList())
        missing = [vid for vid in self.ids if vid not in present]
        if missing:
            raise RuntimeError(f"SUMO did not insert vehicles {missing} at their placed positions")
        for i, s in enumerate(v0):
            if s is not None:
                v.setMaxSpeed(self.ids[i], s)
        self._modes()
        self._subscribe()
        return self.read()

    def read(self):
        """(flat, teleported, collided): `flat` has 4 values per vehicle (present 0/1, lane,
        centre position on the ring, speed); the others are vehicle indices of this step."""
        res = self.conn.vehicle.getAllSubscriptionResults()
        tc = self.tc
        road, lane_var, pos_var, speed_var = self.vars
        flat = [0.0] * (4 * self.n)
        length = self.cfg["length"]
        for vid, r in res.items():
            i = self.index.get(vid)
            edge = r.get(road, "")
            if i is None or not edge.startswith("e"):
                continue
            front = int(edge[1:]) * self.quarter + r[pos_var]
            flat[4 * i] = 1.0
            flat[4 * i + 1] = float(r[lane_var])
            flat[4 * i + 2] = (front - self.half) % length
            flat[4 * i + 3] = r[speed_var]
        sim = self.conn.simulation.getSubscriptionResults()
        tele = [self.index[v] for v in sim.get(tc.VAR_TELEPORT_STARTING_VEHICLES_IDS, ())
                if v in self.index]
        coll = [self.index[v] for v in sim.get(tc.VAR_COLLIDING_VEHICLES_IDS, ())
                if v in self.index]
        return flat, tele, coll

    def step(self, speeds, targets):
        """One step: agent `i` gets `setSpeed(speeds[i])` (None: handed back to its car-following
        model) and, when `targets[i] >= 0`, a lane-change request to that lane for one step
        (executed by SUMO only where its checks allow). Returns `read()`."""
        v = self.conn.vehicle
        # A request lasts half a step: SUMO evaluates it in this step only (with a full step it
        # is still active at the next step's start and a refused change could happen late).
        hold = 0.5 * self.cfg["dt"]
        ids = self.ids
        unknown = self.traci.TraCIException
        for i, s in enumerate(speeds):
            if s is not None:
                try:
                    v.setSpeed(ids[i], s)
                except unknown:
                    pass  # gone from the simulation: `read` reports it absent
        for i, t in enumerate(targets):
            if t >= 0:
                try:
                    v.changeLane(ids[i], t, hold)
                except unknown:
                    pass
        self.conn.simulationStep()
        return self.read()

    def release(self, i):
        """Hand agent `i`'s vehicle back to SUMO's car-following model (a finished agent)."""
        try:
            self.conn.vehicle.setSpeed(self.ids[i], -1)
        except self.traci.TraCIException:
            pass  # no longer in the simulation

    def fork(self):
        """A second SUMO process with this one's state (`simulation.saveState` then
        `loadState`, every value written with 17 digits and the random number generators
        included), so both continue identically under the same commands."""
        twin = SumoSim.__new__(SumoSim)
        twin.__dict__.update(self.__dict__)
        twin.conn = twin.proc = twin.label = twin.vehicles_path = None
        if self.conn is None:
            return twin  # never reset: the twin starts its own SUMO at its first reset
        path = os.path.join(_workdir(), f"state-{self.label}-{_LABELS[0]}.xml")
        self.conn.simulation.saveState(path)
        try:
            twin._start(twin._args(0))
            twin.conn.simulation.loadState(path)
            twin._modes()
            twin._subscribe()
        except Exception:
            twin.close()
            raise
        finally:
            try:
                os.remove(path)
            except OSError:
                pass
        return twin

