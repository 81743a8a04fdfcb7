"""The host's side of the rig protocol: a driver over a serial port, and
:class:`RigEvaluator`, the :class:`~pso_mujoco.evaluate.protocol.Evaluator` over it.

:class:`RigLink` opens a port with pyserial (a real rig's ``/dev/ttyACM0``, or the
virtual rig's pty: the same code), says HELLO, and sends requests stop-and-wait with
retries (spec section 2): a garbled or dropped frame costs a retry after
``reply_timeout``; after ``retries`` a :class:`RigLinkError` says what was sent, how
often and for how long. While a cycle runs it sends a HEARTBEAT every 50 ms of wall
time, so the rig's watchdog stays fed. A rig that sends nothing for ``stall_timeout``
seconds mid-cycle is stalled: the driver ABORTs the cycle (with the same retries) and the
cycle comes back failed ("aborted by the host: the host
gave up waiting") with the rig's recovery; learning goes on.

:class:`RigEvaluator` runs grip cycles through the link: each cycle is SET_PARAMS,
START_CYCLE, the wait (until the STATUS that ends the cycle: the rig's clock),
GET_RESULT (whose echo of the parameters and the cycle id must be what was sent, bit for
bit) and the trace if recording.
It imports no mujoco.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence

from pso_mujoco.control.controller import ControllerConfig
from pso_mujoco.control.cycle import GripCycle
from pso_mujoco.control.impedance import Impedance
from pso_mujoco.control.protocol import ControlLaw
from pso_mujoco.control.types import STOP_REASONS, CycleResult, Params, Recovery, Trace
from pso_mujoco.model.params import ObjectParams
from pso_mujoco.rig.protocol import (
    FAILURES,
    RECOVERIES,
    VERSION,
    Abort,
    ConfigReply,
    Configure,
    Fault,
    FrameDecoder,
    GetLog,
    GetResult,
    GetTrace,
    Heartbeat,
    Hello,
    HelloReply,
    LogChunk,
    Msg,
    Nack,
    NackCode,
    Packet,
    Result,
    RunProfile,
    SetObject,
    SetParams,
    StartCycle,
    Status,
    StatusState,
    TraceChunk,
    failure_text,
    frame,
    seq_next,
)

__all__ = ["RigError", "RigEvaluator", "RigLink", "RigLinkError", "RigNack", "RigPortError"]

HEARTBEAT_PERIOD = 0.05  # s of wall time: the host's heartbeat while a cycle runs
PROBE_AFTER = 0.25  # s of silence mid-cycle before the host asks for the rig's STATUS


class RigError(RuntimeError):
    """The rig refused or broke the protocol (one line)."""


class RigLinkError(RigError):
    """The link is down: no valid answer after every retry."""


class RigPortError(RigLinkError):
    """The port cannot be opened."""


class RigNack(RigError):
    def __init__(self, request: int, nack: Nack) -> None:
        self.nack = nack
        try:
            code = NackCode(nack.code).name
        except ValueError:
            code = str(nack.code)
        super().__init__(f"the rig refused {_name(request)}: {code}")


def _name(kind: int) -> str:
    try:
        return Msg(kind).name
    except ValueError:
        return f"type 0x{kind:02x}"


class RigLink:
    """The protocol over a serial port (module docstring). ``serial``: an open
    pyserial-like object (tests); else ``port`` is opened at ``baudrate``."""

    def __init__(self, *, port: str, baudrate: int = 115200, reply_timeout: float = 0.25,
                 retries: int = 5, stall_timeout: float = 2.0, connect_timeout: float = 30.0,
                 log: Callable[[str], None] | None = None, serial=None) -> None:
        self.port = port
        self.reply_timeout = reply_timeout
        self.retries = retries
        self.stall_timeout = stall_timeout
        self.probe_after = PROBE_AFTER
        self.log = log or (lambda _line: None)
        if serial is None:
            import serial as pyserial

            try:
                serial = pyserial.Serial(port, baudrate=baudrate, timeout=0)
            except (pyserial.SerialException, OSError) as error:
                raise RigPortError(f"cannot open the rig's port {port}: "
                                   f"{getattr(error, 'strerror', None) or error}") from None
        self.serial = serial
        self.decoder = FrameDecoder()
        self.seq = 0
        self.heartbeats = 0
        self.retransmits = 0
        self.frames_sent = 0
        self.bytes_sent = 0
        self.bytes_received = 0
        self.telemetry: list = []  # TELEMETRY frames of the running cycle, if asked for
        self.faults: list[Fault] = []
        self.status: Status | None = None  # the last STATUS
        self.info: HelloReply | None = None
        self._running = False
        self._last_heartbeat = 0.0
        # The first HELLO may wait for a rig that is booting (the virtual rig imports MuJoCo).
        self.hello(retries=max(retries, int(math.ceil(connect_timeout / reply_timeout))))
        self.retransmits = 0  # counted from the connection on (not the HELLOs of a boot)

    # --- context --------------------------------------------------------------------------
    def __enter__(self) -> RigLink:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        if self.serial is not None:
            self.serial.close()
            self.serial = None

    # --- bytes ----------------------------------------------------------------------------
    def _write(self, data: bytes) -> None:
        self.serial.write(data)
        self.frames_sent += 1
        self.bytes_sent += len(data)

    def _receive(self, timeout: float) -> list[Packet]:
        """Packets that arrive within ``timeout`` s (at least one read)."""
        serial = self.serial
        serial.timeout = max(0.0, timeout)
        data = serial.read(max(1, serial.in_waiting))
        if data:
            waiting = serial.in_waiting
            if waiting:
                data += serial.read(waiting)
            self.bytes_received += len(data)
        packets = []
        for packet in self.decoder.feed(data):
            if packet.reply:
                packets.append(packet)
            else:
                self._unsolicited(packet)
                packets.append(packet)
        return packets

    def _unsolicited(self, packet: Packet) -> None:
        try:
            if packet.type == Msg.STATUS:
                self.status = Status.unpack(packet.payload)
            elif packet.type == Msg.FAULT:
                fault = Fault.unpack(packet.payload)
                self.faults.append(fault)
                name = Fault.NAMES[fault.code] if fault.code < len(Fault.NAMES) else fault.code
                self.log(f"rig fault at tick {fault.tick}: {name} ({fault.value:g})")
            elif packet.type == Msg.TELEMETRY:
                from pso_mujoco.rig.protocol import Telemetry

                self.telemetry.append((packet.seq, Telemetry.unpack(packet.payload)))
        except ValueError:
            pass  # the decoder checked the length: a type this host does not know

    def heartbeat(self) -> None:
        self.heartbeats += 1
        self._write(frame(Msg.HEARTBEAT, self.heartbeats & 0xFFFF,
                          Heartbeat(counter=self.heartbeats & 0xFFFFFFFF).pack()))
        self._last_heartbeat = time.monotonic()

    # --- requests -------------------------------------------------------------------------
    def request(self, kind: int, payload: bytes = b"", *, retries: int | None = None) -> Packet:
        """Send one request, stop-and-wait, and return its reply (not a NACK: RigNack)."""
        tries = 1 + (self.retries if retries is None else retries)
        self.seq = seq_next(self.seq)
        seq = self.seq
        data = frame(kind, seq, payload)
        started = time.monotonic()
        resynced = False
        attempt = 0
        while attempt < tries:
            if attempt:
                self.retransmits += 1
            # A lone 0x00 first ends whatever partial frame the rig may hold (spec 1).
            self._write(b"\x00" + data if attempt or kind == Msg.HELLO else data)
            attempt += 1
            deadline = time.monotonic() + self.reply_timeout
            while True:
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                reply = next((p for p in self._receive(left) if p.reply and p.seq == seq),
                             None)
                if reply is None:
                    continue
                if reply.type != Msg.NACK:
                    return reply
                nack = Nack.unpack(reply.payload)
                if nack.code == NackCode.BAD_SEQ and kind != Msg.HELLO and not resynced:
                    resynced = True  # the rig lost our numbering: HELLO, then send it again
                    self.hello()
                    self.seq = seq_next(self.seq)
                    seq = self.seq
                    data = frame(kind, seq, payload)
                    attempt = 0
                    break
                raise RigNack(kind, nack)
        raise RigLinkError(f"the rig on {self.port} did not answer {_name(kind)}: {tries} "
                           f"tries over {time.monotonic() - started:.1f} s")

    def hello(self, *, retries: int | None = None) -> HelloReply:
        reply = self.request(Msg.HELLO, Hello().pack(), retries=retries)
        if reply.type != Msg.HELLO_REPLY:
            raise RigError(f"the rig answered HELLO with {_name(reply.type)}")
        info = HelloReply.unpack(reply.payload)
        if info.version != VERSION:
            raise RigError(f"the rig speaks protocol version {info.version}; this host "
                           f"speaks {VERSION}")
        self.info = info
        return info

    def get_status(self) -> Status:
        return Status.unpack(self._expect(Msg.GET_STATUS, b"", Msg.STATUS).payload)

    def _expect(self, kind: int, payload: bytes, answer: int, **options) -> Packet:
        reply = self.request(kind, payload, **options)
        if reply.type != answer:
            raise RigError(f"the rig answered {_name(kind)} with {_name(reply.type)}")
        if answer == Msg.STATUS:
            self.status = Status.unpack(reply.payload)
        return reply

    def configure(self, settings: Configure) -> ConfigReply:
        return ConfigReply.unpack(self._expect(Msg.CONFIGURE, settings.pack(),
                                               Msg.CONFIG_REPLY).payload)

    def set_object(self, name: str) -> None:
        self._expect(Msg.SET_OBJECT, SetObject(name=name).pack(), Msg.ACK)

    def run_cycle(self, params: tuple[float, float, float], *, cycle_id: int,
                  record: bool = False, telemetry: bool = False,
                  decimation: int = 1) -> tuple[Result, list]:
        """One cycle on the rig: (its RESULT, its trace rows if ``record``)."""
        sent = SetParams(*params)
        self._expect(Msg.SET_PARAMS, sent.pack(), Msg.ACK)
        params_seq = self.seq
        flags = (StartCycle.RECORD if record else 0) | (StartCycle.TELEMETRY if telemetry else 0)
        self.telemetry = []
        self._expect(Msg.START_CYCLE, StartCycle(cycle_id=cycle_id, params_seq=params_seq,
                                                 flags=flags, decimation=decimation).pack(),
                     Msg.ACK)
        self._wait(cycle_id)
        result = Result.unpack(self._expect(Msg.GET_RESULT, GetResult(cycle_id).pack(),
                                            Msg.RESULT).payload)
        if result.cycle_id != cycle_id or (result.m, result.b, result.k) != tuple(params):
            raise RigError(f"the rig's result for cycle {cycle_id} names cycle "
                           f"{result.cycle_id} with m={result.m!r} b={result.b!r} "
                           f"k={result.k!r}: not what was set; discarded")
        rows = []
        while len(rows) < result.trace_rows:
            chunk = TraceChunk.unpack(self._expect(
                Msg.GET_TRACE, GetTrace(cycle_id, len(rows)).pack(), Msg.TRACE).payload)
            if chunk.cycle_id != cycle_id or chunk.first_row != len(rows) or not chunk.rows:
                raise RigError(f"the rig's trace for cycle {cycle_id} is out of order")
            rows.extend(chunk.rows)
        return result, rows

    def _wait(self, cycle_id: int, *, stall_timeout: float | None = None,
              done: Callable[[Status], bool] | None = None) -> None:
        """Until the rig reports ``cycle_id`` done (heartbeats meanwhile); a stalled rig's
        cycle is ABORTed (module docstring)."""
        done = done or (lambda status: status.done_id == cycle_id)
        stall = self.stall_timeout if stall_timeout is None else stall_timeout
        self._running = True
        try:
            last = probed = time.monotonic()
            self.heartbeat()
            while True:
                packets = self._receive(HEARTBEAT_PERIOD)
                now = time.monotonic()
                if packets:
                    last = probed = now
                elif now - probed > self.probe_after:
                    # Quiet: the STATUS that ends the cycle may have been lost; ask once.
                    probed = now
                    try:
                        self._expect(Msg.GET_STATUS, b"", Msg.STATUS, retries=0)
                        last = time.monotonic()
                    except RigLinkError:
                        pass
                if self.status is not None and done(self.status):
                    return
                if now - self._last_heartbeat >= HEARTBEAT_PERIOD:
                    self.heartbeat()
                if now - last > stall:
                    break
            if not cycle_id:
                raise RigLinkError(f"the rig on {self.port} sent nothing for {stall:g} s "
                                   "during its profile")
            self.log(f"the rig on {self.port} sent nothing for {stall:g} s during cycle "
                     f"{cycle_id}: aborting it")
            self._expect(Msg.ABORT, Abort(cycle_id=cycle_id, reason=1).pack(), Msg.ACK,
                         retries=max(self.retries, 20))
            while not done(self.get_status()):
                self._receive(HEARTBEAT_PERIOD)
                self.heartbeat()
        finally:
            self._running = False

    def run_profile(self, *, contact: bool = True, sample_period: float = 5e-4,
                    timeout: float = 600.0) -> list[tuple[float, ...]]:
        """The identification profile on the rig; its log rows (time, V, A, rad, N)."""
        self._expect(Msg.RUN_PROFILE, RunProfile(profile=RunProfile.IDENTIFICATION,
                                                 flags=int(contact), reserved=0,
                                                 sample_period=sample_period).pack(), Msg.ACK)
        # The rig answers nothing while the profile runs: wait for the STATUS that ends it.
        self.status = None
        self._wait(0, stall_timeout=timeout,
                   done=lambda status: status.state != StatusState.PROFILE)
        rows: list[tuple[float, ...]] = []
        chunk = LogChunk.unpack(self._expect(Msg.GET_LOG, GetLog(0).pack(), Msg.LOG).payload)
        rows.extend(chunk.rows)
        while len(rows) < chunk.total_rows:
            chunk = LogChunk.unpack(self._expect(Msg.GET_LOG, GetLog(len(rows)).pack(),
                                                 Msg.LOG).payload)
            if chunk.first_row != len(rows) or not chunk.rows:
                raise RigError("the rig's log is out of order")
            rows.extend(chunk.rows)
        return rows


_CODES = {"c": "c", "p": "python", "n": None, "": None}


class RigEvaluator:
    """Grip cycles on a rig through a :class:`RigLink`: an
    :class:`~pso_mujoco.evaluate.protocol.Evaluator` (module docstring).

    ``force_command``, ``hold_time``, ``check_every`` (s, the rig's supervisor look),
    ``bang_bang``, ``law`` and ``force_rate_bound`` (N per tick; nan: the rig's own) go to
    the rig in CONFIGURE; ``cycle`` and ``controller_config`` are what it answers. Made
    where the in-process job makes an :class:`~pso_mujoco.evaluate.online.InStepEvaluator`,
    the rig makes its own there too.
    """

    def __init__(self, *, link: RigLink, force_command: float = 10.0, hold_time: float = 1.0,
                 check_every: float = 0.01, bang_bang: bool = True,
                 law: ControlLaw = Impedance(),
                 force_rate_bound: float = math.nan) -> None:
        if not isinstance(law, Impedance):
            raise ValueError(f"the rig's firmware runs the Impedance law only, got {law!r}")
        self.link = link
        reply = link.configure(Configure(force_command=force_command, hold_time=hold_time,
                                         check_every=check_every,
                                         force_rate_bound=force_rate_bound,
                                         stiffest=math.nan, bang_bang=int(bang_bang),
                                         law=0 if law.form == "indirect" else 1))
        info = link.hello()  # the code the rig runs, now that its controller is made
        self.control_code = _CODES.get(info.control_code, "python")
        self.control_code_reason = None
        self.motor_code = _CODES.get(info.motor_code)
        self.parameters = law.parameters
        self.cycle = GripCycle(force_command=reply.force_command,
                               open_position=reply.open_position, hold_time=reply.hold_time,
                               close_timeout=reply.close_timeout,
                               open_timeout=reply.open_timeout,
                               max_travel=None if math.isnan(reply.max_travel)
                               else reply.max_travel,
                               search_travel=None if math.isnan(reply.search_travel)
                               else reply.search_travel)
        self.controller_config = ControllerConfig(
            control_period=reply.control_period, supply_voltage=reply.supply_voltage,
            bang_bang=bang_bang, kp=reply.kp, kd=reply.kd, force_limit=reply.force_limit,
            force_rate_bound=reply.force_rate_bound)
        self.recoveries: list[Recovery] = []
        self._trace: Trace | None = None
        self._start = link.get_status().time
        self.rig_time = self._start  # s, the rig's clock after the last cycle
        self._cycle_id = link.status.cycle_id

    @property
    def time(self) -> float:
        return self.rig_time - self._start

    def set_object(self, obj: ObjectParams) -> None:
        try:
            self.link.set_object(obj.name)
        except RigNack as error:
            raise ValueError(f"the rig cannot swap in object {obj.name!r}: "
                             f"{NackCode(error.nack.code).name}") from None

    def record(self, capacity: int | None) -> Trace | None:
        self._trace = None if capacity is None else Trace(capacity)
        return self._trace

    def run_cycles(self, params: Sequence[Params]) -> list[CycleResult]:
        return [self.run_cycle(item) for item in params]

    def run_cycle(self, params: Params) -> CycleResult:
        self._cycle_id += 1
        values = tuple(float(v) for v in params.as_tuple())
        result, rows = self.link.run_cycle(values, cycle_id=self._cycle_id,
                                           record=self._trace is not None)
        trace = self._trace
        if trace is not None:
            for r in rows:
                trace.append(r.t, r.force, r.command, r.voltage, r.angle, float(r.in_band),
                             float(r.phase), r.current, r.travel)
        self.rig_time = self.link.status.time  # the STATUS that ended the cycle
        if result.failure >= len(FAILURES) or result.stop >= len(STOP_REASONS) or (
                result.recovery >= len(RECOVERIES)):
            raise RigError(f"the rig's result for cycle {self._cycle_id} has unknown codes "
                           f"(failure {result.failure}, stop {result.stop}, "
                           f"recovery {result.recovery})")
        failed = failure_text(result.failure, result.detail)
        recovery = RECOVERIES[result.recovery]
        if recovery:
            self.recoveries.append(Recovery(time=result.recovery_time, cycle=result.cycle_index,
                                            reason=failed, action=recovery,
                                            duration=result.recovery_duration,
                                            jaw_position=result.recovery_jaw))
        return CycleResult(params=params, ise=result.ise, close_ise=result.close_ise,
                           peak_force=result.peak_force, max_abs_error=result.max_abs_error,
                           bangbang_fraction=result.bangbang_fraction,
                           reached_band=bool(result.reached_band),
                           tripped=bool(result.tripped), failed=failed,
                           start_time=result.start_time, duration=result.duration,
                           stopped=STOP_REASONS[result.stop], recovery=recovery,
                           glitches=result.glitches)

    @property
    def link_lost(self) -> bool:
        status = self.link.status
        return status is not None and status.state == StatusState.LINK_LOST
