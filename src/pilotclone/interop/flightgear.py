"""FlightGear native-FDM output: the aircraft's state as ``FGNetFDM`` UDP packets.

FlightGear draws an aircraft whose flight model runs elsewhere when started with
``--native-fdm=socket,in,30,,5550,udp --fdm=external`` (FlightGear's command-line options): each
UDP datagram is one ``FGNetFDM`` structure, version 24, 408 bytes, every field in network
(big-endian) byte order. The layout (:data:`FDM_LAYOUT`, field names as in the C header)
is FlightGear's ``src/Network/net_fdm.hxx`` (the same file as JSBSim's
``src/input_output/net_fdm.hxx``): version and padding (uint32), longitude, latitude
(geodetic, rad) and altitude (m above sea level) as doubles, then floats for height above
ground (m), phi/theta/psi (rad), alpha/beta (rad), the Euler-angle rates (rad/s), calibrated
airspeed (kt), climb rate (ft/s), velocities north/east/down (ft/s) and body-axis velocities
relative to the air mass (ft/s), the pilot's body accelerations (ft/s^2), stall warning and
slip-ball deflection; engines (4), tanks (4) and wheels (3) blocks; time; and the surface
positions normalised to -1..1.

What FlightGear's reader (``src/Network/native_fdm.cxx``, ``FGNetFDM2Props``) does with a
packet, and so what is filled here:

* it reads exactly ``sizeof(FGNetFDM)`` = 408 bytes and ignores a packet of another version;
* a height above ground below -9000 m makes it take the height from its own scenery:
  :data:`AGL_FROM_SCENERY` is sent unless a ground elevation is given;
* position from :func:`~pilotclone.interop.geodetic.local_to_geodetic` (the flat-earth run laid
  around a :class:`~pilotclone.interop.geodetic.GeoOrigin`); attitude and aerodynamic angles
  as the model gives them; Euler rates from the body rates by the Euler kinematic equations
  (Stevens & Lewis, *Aircraft Control and Simulation*, ch. 1, as the model's own kinematics;
  cos(theta) kept at least 1e-3 in size so that the yaw rate stays finite through the
  vertical); north/east/down velocity = DCM x body velocity (u, v, w) = (V cos a cos b,
  V sin b, V sin a cos b);
* the pilot's accelerations are the specific force at the centre of gravity in body axes,
  from the model's state derivative where the aircraft gives one (the F-16 does): with
  ``u_dot = r v - q w - g sin(theta) + X/m`` etc. (the model's force equations) solved for
  ``X/m, Y/m, Z/m``; otherwise ``(0, 0, -n_z g)`` from its normal load factor. The slip
  ball is ``atan2(A_Y, -A_Z)`` in degrees (positive right);
* calibrated airspeed from the model's Mach number and dynamic pressure
  (:func:`calibrated_airspeed_kt`) where the aircraft gives air data, else true airspeed;
* the engine is reported running (state 2); rpm, fuel, temperatures and pressures, which
  the model does not have, are 0; gear up (3 wheels, position 0, no weight on wheels);
  ``cur_time`` the Unix time, ``warp`` 0, ``visibility`` 0 (the reader ignores all three);
* surfaces normalised by their position limits in FlightGear's sense (positive elevator
  nose down, positive aileron rolls right, positive rudder yaws right). The Stevens & Lewis
  F-16 has positive aileron rolling left and positive rudder yawing left (its roll and yaw
  moment derivatives are negative), so those two change sign; left aileron = the roll
  command, right aileron its negative.

:class:`FlightGearOutput` sends one aircraft's packets to ``HOST:PORT`` without ever
blocking the flight (a full socket buffer drops the packet and counts it); a port nobody
listens on, which the operating system reports on loopback, is counted as refused.
:class:`FDMListener` is the other end (a loopback receiver decoding packets) for tests and
checks without FlightGear.
"""

from __future__ import annotations

import errno
import socket
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from pilotclone.aircraft.attitude import euler_to_dcm
from pilotclone.aircraft.base import N_CONTROLS, N_STATES, Aircraft, Array, ControlLimits
from pilotclone.aircraft.f16.data import G_FPS2
from pilotclone.errors import PilotcloneError
from pilotclone.interop.geodetic import FT_TO_M, GeoOrigin, local_to_geodetic

#: ``FG_NET_FDM_VERSION`` of the layout below.
FG_NET_FDM_VERSION = 24
#: Sent as the height above ground to let FlightGear take it from its scenery (its reader
#: does so for any value below -9000 m).
AGL_FROM_SCENERY = -9999.0
#: Engine state "running" (the reader: 0 off, 1 cranking, 2 running).
ENGINE_RUNNING = 2

_F4, _F8, _U4, _I4 = ">f4", ">f8", ">u4", ">i4"
#: ``FGNetFDM`` version 24, field by field: (name, big-endian type, count).
FDM_LAYOUT: tuple[tuple[str, str, int], ...] = (
    ("version", _U4, 1),
    ("padding", _U4, 1),
    ("longitude", _F8, 1),
    ("latitude", _F8, 1),
    ("altitude", _F8, 1),
    ("agl", _F4, 1),
    ("phi", _F4, 1),
    ("theta", _F4, 1),
    ("psi", _F4, 1),
    ("alpha", _F4, 1),
    ("beta", _F4, 1),
    ("phidot", _F4, 1),
    ("thetadot", _F4, 1),
    ("psidot", _F4, 1),
    ("vcas", _F4, 1),
    ("climb_rate", _F4, 1),
    ("v_north", _F4, 1),
    ("v_east", _F4, 1),
    ("v_down", _F4, 1),
    ("v_wind_body_north", _F4, 1),
    ("v_wind_body_east", _F4, 1),
    ("v_wind_body_down", _F4, 1),
    ("A_X_pilot", _F4, 1),
    ("A_Y_pilot", _F4, 1),
    ("A_Z_pilot", _F4, 1),
    ("stall_warning", _F4, 1),
    ("slip_deg", _F4, 1),
    ("num_engines", _U4, 1),
    ("eng_state", _U4, 4),
    ("rpm", _F4, 4),
    ("fuel_flow", _F4, 4),
    ("fuel_px", _F4, 4),
    ("egt", _F4, 4),
    ("cht", _F4, 4),
    ("mp_osi", _F4, 4),
    ("tit", _F4, 4),
    ("oil_temp", _F4, 4),
    ("oil_px", _F4, 4),
    ("num_tanks", _U4, 1),
    ("fuel_quantity", _F4, 4),
    ("num_wheels", _U4, 1),
    ("wow", _U4, 3),
    ("gear_pos", _F4, 3),
    ("gear_steer", _F4, 3),
    ("gear_compression", _F4, 3),
    ("cur_time", _U4, 1),
    ("warp", _I4, 1),
    ("visibility", _F4, 1),
    ("elevator", _F4, 1),
    ("elevator_trim_tab", _F4, 1),
    ("left_flap", _F4, 1),
    ("right_flap", _F4, 1),
    ("left_aileron", _F4, 1),
    ("right_aileron", _F4, 1),
    ("rudder", _F4, 1),
    ("nose_wheel", _F4, 1),
    ("speedbrake", _F4, 1),
    ("spoilers", _F4, 1),
)
#: The packet as a packed numpy record (no padding beyond the header's own field).
FDM_DTYPE = np.dtype([(n, t) if c == 1 else (n, t, (c,)) for n, t, c in FDM_LAYOUT])
#: ``sizeof(FGNetFDM)``.
FDM_SIZE = FDM_DTYPE.itemsize

#: Sea-level standard pressure (lbf/ft^2) and speed of sound (kt): U.S. Standard Atmosphere
#: 1976 (101,325 Pa; 340.294 m/s), the references calibrated airspeed is defined against.
P0_LBF_FT2 = 2116.22
A0_KT = 661.479
#: True airspeed ft/s -> kt (1 kt = 1852 m / 3600 s).
FPS_TO_KT = FT_TO_M * 3600.0 / 1852.0
_GAMMA = 1.4  # ratio of specific heats of air

# signs that turn the model's surface deflections into FlightGear's (see the module doc)
_ELEVATOR_SIGN, _AILERON_SIGN, _RUDDER_SIGN = 1.0, -1.0, -1.0


class FlightGearError(PilotcloneError, OSError):
    """An address that cannot be sent to or listened on, or a packet that is not an
    ``FGNetFDM`` version 24."""


def parse_address(text: str, *, option: str = "--flightgear") -> tuple[str, int]:
    """``HOST:PORT`` (``[v6 address]:PORT`` for IPv6) as (host, port); port 1..65535."""
    host, sep, port_s = str(text).strip().rpartition(":")
    host = host.strip("[]")
    try:
        port = int(port_s)
    except ValueError:
        port = -1
    if not sep or not host or not 1 <= port <= 65535:
        raise FlightGearError(
            f"{option} {text!r}: expected HOST:PORT with a port 1..65535, e.g. 127.0.0.1:5550"
        )
    return host, port


def calibrated_airspeed_kt(mach: Array, qbar_lbf_ft2: Array) -> Array:
    """Calibrated airspeed (kt) from Mach number and dynamic pressure.

    Static pressure from ``qbar = (gamma/2) p M^2``; the pitot's impact pressure ``qc`` from
    the isentropic relation ``qc = p ((1 + 0.2 M^2)^3.5 - 1)`` below Mach 1 and Rayleigh's
    pitot formula ``qc = p ((1.2 M^2)^3.5 (6 / (7 M^2 - 1))^2.5 - 1)`` above; then the speed
    that gives that ``qc`` at sea-level standard conditions, ``CAS = a0 sqrt(5 ((qc/p0 +
    1)^(2/7) - 1))`` (the subsonic inverse, exact while CAS < a0 = 661.5 kt). Anderson,
    *Introduction to Flight*, ch. 4 (the measurement of airspeed), gives the three relations.
    """
    m = np.maximum(np.asarray(mach, dtype=np.float64), 1e-9)
    q = np.asarray(qbar_lbf_ft2, dtype=np.float64)
    p = q / (0.5 * _GAMMA * m * m)
    m2 = m * m
    with np.errstate(invalid="ignore", divide="ignore"):
        sub = (1.0 + 0.2 * m2) ** 3.5 - 1.0
        sup = (1.2 * m2) ** 3.5 * (6.0 / (7.0 * m2 - 1.0)) ** 2.5 - 1.0
    qc = p * np.where(m <= 1.0, sub, sup)
    return A0_KT * np.sqrt(5.0 * ((qc / P0_LBF_FT2 + 1.0) ** (2.0 / 7.0) - 1.0))


def body_velocity_fps(x: Array) -> Array:
    """Body-axis velocity (u, v, w) (B, 3), ft/s, of states (B, 13) from vt, alpha, beta."""
    vt, a, b = x[:, 0], x[:, 1], x[:, 2]
    return np.stack([vt * np.cos(a) * np.cos(b), vt * np.sin(b), vt * np.sin(a) * np.cos(b)], 1)


def euler_rates(x: Array) -> Array:
    """(phi_dot, theta_dot, psi_dot) (B, 3), rad/s, from the body rates: the Euler kinematic
    equations, cos(theta) kept at least 1e-3 in size (finite through the vertical)."""
    phi, th = x[:, 3], x[:, 4]
    p, q, r = x[:, 6], x[:, 7], x[:, 8]
    cth = np.cos(th)
    cth = np.where(np.abs(cth) < 1e-3, np.copysign(1e-3, cth), cth)
    qs_rc = q * np.sin(phi) + r * np.cos(phi)
    return np.stack(
        [p + np.sin(th) / cth * qs_rc, q * np.cos(phi) - r * np.sin(phi), qs_rc / cth], 1
    )


def specific_force_fps2(x: Array, xdot: Array, g_fps2: float = G_FPS2) -> Array:
    """Specific force at the centre of gravity in body axes (B, 3), ft/s^2 (-g along z in
    level flight), from states and their derivatives: the force equations
    ``u_dot = r v - q w - g sin(theta) + X/m`` (and likewise ``v_dot``, ``w_dot``) solved for
    ``(X, Y, Z) / m``, with ``u_dot, v_dot, w_dot`` from ``vt_dot, alpha_dot, beta_dot``."""
    vt, a, b = x[:, 0], x[:, 1], x[:, 2]
    phi, th = x[:, 3], x[:, 4]
    p, q, r = x[:, 6], x[:, 7], x[:, 8]
    vtd, ad, bd = xdot[:, 0], xdot[:, 1], xdot[:, 2]
    ca, sa, cb, sb = np.cos(a), np.sin(a), np.cos(b), np.sin(b)
    u, v, w = vt * ca * cb, vt * sb, vt * sa * cb
    ud = vtd * ca * cb - vt * sa * ad * cb - vt * ca * sb * bd
    vd = vtd * sb + vt * cb * bd
    wd = vtd * sa * cb + vt * ca * ad * cb - vt * sa * sb * bd
    fx = ud - r * v + q * w + g_fps2 * np.sin(th)
    fy = vd - p * w + r * u - g_fps2 * np.cos(th) * np.sin(phi)
    fz = wd - q * u + p * v - g_fps2 * np.cos(th) * np.cos(phi)
    return np.stack([fx, fy, fz], 1)


def fdm_records(
    x: Array,
    u: Array,
    *,
    origin: GeoOrigin,
    limits: ControlLimits,
    accel_body_fps2: Array,
    vcas_kt: Array,
    unix_time: float,
    ground_elevation_m: float | None = None,
) -> np.ndarray:
    """``FGNetFDM`` records (B,) of :data:`FDM_DTYPE` for states (B, 13) and applied controls
    (B, 4); ``accel_body_fps2`` (B, 3) the pilot's specific force, ``vcas_kt`` (B,)
    calibrated airspeed. ``rec.tobytes()`` of one record is the packet."""
    x = np.asarray(x, dtype=np.float64).reshape(-1, N_STATES)
    u = np.asarray(u, dtype=np.float64).reshape(-1, N_CONTROLS)
    b = x.shape[0]
    rec = np.zeros(b, dtype=FDM_DTYPE)
    lat, lon, alt = local_to_geodetic(x[:, 9], x[:, 10], x[:, 11], origin)
    rec["version"] = FG_NET_FDM_VERSION
    rec["longitude"], rec["latitude"], rec["altitude"] = np.radians(lon), np.radians(lat), alt
    rec["agl"] = AGL_FROM_SCENERY if ground_elevation_m is None else alt - ground_elevation_m
    for j, name in enumerate(("alpha", "beta", "phi", "theta", "psi"), start=1):
        rec[name] = x[:, j]
    er = euler_rates(x)
    rec["phidot"], rec["thetadot"], rec["psidot"] = er[:, 0], er[:, 1], er[:, 2]
    rec["vcas"] = vcas_kt
    vb = body_velocity_fps(x)
    vn = np.einsum("bij,bj->bi", euler_to_dcm(x[:, 3], x[:, 4], x[:, 5]), vb)
    rec["v_north"], rec["v_east"], rec["v_down"] = vn[:, 0], vn[:, 1], vn[:, 2]
    rec["climb_rate"] = -vn[:, 2]
    rec["v_wind_body_north"], rec["v_wind_body_east"] = vb[:, 0], vb[:, 1]
    rec["v_wind_body_down"] = vb[:, 2]
    acc = np.asarray(accel_body_fps2, dtype=np.float64).reshape(b, 3)
    rec["A_X_pilot"], rec["A_Y_pilot"], rec["A_Z_pilot"] = acc[:, 0], acc[:, 1], acc[:, 2]
    rec["slip_deg"] = np.degrees(np.arctan2(acc[:, 1], -acc[:, 2]))
    rec["num_engines"] = 1
    rec["eng_state"][:, 0] = ENGINE_RUNNING
    rec["num_wheels"] = 3
    rec["cur_time"] = int(unix_time) & 0xFFFFFFFF
    high = limits.high
    rec["elevator"] = _ELEVATOR_SIGN * u[:, 1] / high[1]
    rec["left_aileron"] = _AILERON_SIGN * u[:, 2] / high[2]
    rec["right_aileron"] = -rec["left_aileron"]
    rec["rudder"] = _RUDDER_SIGN * u[:, 3] / high[3]
    return rec


def encode_fdm(rec: np.ndarray) -> list[bytes]:
    """The packets (bytes of :data:`FDM_SIZE` each) of records from :func:`fdm_records`."""
    raw = np.ascontiguousarray(rec, dtype=FDM_DTYPE).tobytes()
    return [raw[i : i + FDM_SIZE] for i in range(0, len(raw), FDM_SIZE)]


def decode_fdm(data: bytes) -> dict[str, Any]:
    """One packet as ``{field: value}`` (arrays as tuples); raises :class:`FlightGearError`
    for a packet of another size or version."""
    if len(data) != FDM_SIZE:
        raise FlightGearError(f"an FGNetFDM packet has {FDM_SIZE} bytes, got {len(data)}")
    rec = np.frombuffer(data, dtype=FDM_DTYPE)[0]
    if int(rec["version"]) != FG_NET_FDM_VERSION:
        raise FlightGearError(
            f"FGNetFDM version {int(rec['version'])}, this reads version {FG_NET_FDM_VERSION}"
        )
    out: dict[str, Any] = {}
    for name, _, count in FDM_LAYOUT:
        v = rec[name]
        out[name] = tuple(v.tolist()) if count > 1 else v.item()
    return out


def flight_quantities(
    aircraft: Aircraft, x: Array, u: Array, load_factor: Array
) -> tuple[Array, Array]:
    """(specific force (B, 3) ft/s^2, calibrated airspeed (B,) kt) of finite states (B, 13)
    under applied controls (B, 4) with normal load factors (B,): from the aircraft's
    derivative and air data where it has them (see the module doc), else from the load
    factor and the true airspeed."""
    derivs = getattr(aircraft, "derivatives_and_load_factor", None)
    if derivs is not None:
        xdot, _ = derivs(x, u)
        acc = specific_force_fps2(x, xdot)
    else:
        acc = np.zeros((x.shape[0], 3))
        acc[:, 2] = -np.asarray(load_factor, dtype=np.float64).reshape(-1) * G_FPS2
    air = getattr(aircraft, "air_data", None)
    if air is not None:
        vcas = calibrated_airspeed_kt(*air(x[:, 0], x[:, 11]))
    else:
        vcas = x[:, 0] * FPS_TO_KT
    return acc, vcas


@dataclass
class OutputCounts:
    """What a :class:`FlightGearOutput` did: packets handed to the network, refused (nothing
    listening, reported by the host), dropped (socket buffer full) and failed otherwise (the
    first such error kept)."""

    sent: int = 0
    refused: int = 0
    dropped: int = 0
    failed: int = 0
    first_error: str | None = None

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


class FlightGearOutput:
    """Streams one aircraft (row ``row`` of the batch) to FlightGear at ``address``
    (``HOST:PORT``), a packet per call of :meth:`send`.

    The host is resolved and the socket connected at construction: a host that cannot be
    resolved or reached raises :class:`FlightGearError` naming it. Sending never blocks.
    """

    def __init__(
        self,
        address: str,
        *,
        aircraft: Aircraft,
        origin: GeoOrigin | None = None,
        row: int = 0,
        ground_elevation_m: float | None = None,
    ) -> None:
        self.host, self.port = parse_address(address)
        self.aircraft = aircraft
        self.origin = origin or GeoOrigin()
        self.row = row
        self.ground_elevation_m = ground_elevation_m
        self.counts = OutputCounts()
        try:
            info = socket.getaddrinfo(self.host, self.port, type=socket.SOCK_DGRAM)
        except socket.gaierror as e:
            raise FlightGearError(
                f"cannot resolve host {self.host!r} of --flightgear {address}: {e.strerror}"
            ) from None
        family, kind, proto, _, sockaddr = info[0]
        self._sock = socket.socket(family, kind, proto)
        try:
            self._sock.connect(sockaddr)
        except OSError as e:
            self._sock.close()
            raise FlightGearError(
                f"cannot send to {self.host}:{self.port} (--flightgear): {e.strerror or e}; "
                "is the host reachable?"
            ) from None
        self._sock.setblocking(False)

    @property
    def address(self) -> str:
        return f"{self.host}:{self.port}"

    def send(self, x: Array, u: Array) -> bool:
        """Send the packet of states (B, 13) and applied controls (B, 4) for :attr:`row`
        (the aircraft's load factor is read as it is now: call this while the aircraft is
        at ``x``); False (nothing sent) when that row is not finite (the run has ended)."""
        xr = np.asarray(x, dtype=np.float64)[self.row : self.row + 1]
        ur = np.asarray(u, dtype=np.float64)[self.row : self.row + 1]
        if not (np.isfinite(xr).all() and np.isfinite(ur).all()):
            return False
        nz = np.asarray(self.aircraft.load_factor, dtype=np.float64)[self.row : self.row + 1]
        acc, vcas = flight_quantities(self.aircraft, xr, ur, nz)
        rec = fdm_records(
            xr,
            ur,
            origin=self.origin,
            limits=self.aircraft.control_limits,
            accel_body_fps2=acc,
            vcas_kt=vcas,
            unix_time=time.time(),
            ground_elevation_m=self.ground_elevation_m,
        )
        try:
            self._sock.send(encode_fdm(rec)[0])
            self.counts.sent += 1
        except ConnectionRefusedError:
            self.counts.refused += 1
        except BlockingIOError:
            self.counts.dropped += 1
        except OSError as e:
            self.counts.failed += 1
            self.counts.first_error = self.counts.first_error or str(e)
        return True

    def close(self) -> None:
        self._sock.close()

    def __enter__(self) -> FlightGearOutput:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def summary(self) -> str:
        """One line for the end of a flight."""
        c = self.counts
        line = f"FlightGear {self.address}: {c.sent} packets sent"
        if c.refused:
            line += f", {c.refused} refused (nothing listening at {self.address}?)"
        if c.dropped:
            line += f", {c.dropped} dropped (socket buffer full)"
        if c.failed:
            line += f", {c.failed} failed ({c.first_error})"
        return line


class FDMListener:
    """A UDP receiver of ``FGNetFDM`` packets on ``host:port`` (port 0: any free port, see
    :attr:`port`): what FlightGear's ``--native-fdm=socket,in,...`` does, for tests and
    checks. A port in use raises :class:`FlightGearError` naming it."""

    def __init__(self, host: str = "127.0.0.1", port: int = 0) -> None:
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.bind((host, port))
        except OSError as e:
            self._sock.close()
            raise FlightGearError(
                f"cannot listen on {host}:{port}: {e.strerror or e}"
                + (" (the port is in use; choose another)" if e.errno == errno.EADDRINUSE else "")
            ) from None
        self.host, self.port = self._sock.getsockname()[:2]

    def receive(self, timeout_s: float = 1.0) -> dict[str, Any]:
        """The next packet, decoded (:func:`decode_fdm`); ``TimeoutError`` after ``timeout_s``."""
        self._sock.settimeout(timeout_s)
        data = self._sock.recv(65536)
        return decode_fdm(data)

    def close(self) -> None:
        self._sock.close()

    def __enter__(self) -> FDMListener:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
