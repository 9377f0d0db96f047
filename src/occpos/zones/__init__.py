"""Safety zones in floor metres: protective and warning fields, separation distance, fail-safe states, events.

**occpos is a monitoring and assistance layer, not a safety-rated device: no PL/SIL; the safety function belongs to
certified devices.** A zone state from occpos may warn people, slow a machine or log near misses; it must never be
the only thing that stops a hazardous motion.

Modules (one job each):

* :mod:`occpos.zones.spec`: the zone file ``format: occpos-zones/1`` (reader, range checks, one-line errors).
* :mod:`occpos.zones.motion`: moving zones: the machine pose by time (pose CSV or MQTT topic) and placement.
* :mod:`occpos.zones.geometry`: distance from people to the zone polygons and the unit vector toward the nearest
  polygon point, vectorised over people x zones x edges.
* :mod:`occpos.zones.decision`: the separation rule of one frame (d, sigma_d, Z, S = K * T + C or the ISO/TS 15066
  S_p, margins).
* :mod:`occpos.zones.state`: the per-zone state machine (restart interlock, fault after ``max_age``) and events.
* :mod:`occpos.zones.output`: ``events.jsonl`` and ``zone_states.csv``, flushed per frame.
* :mod:`occpos.zones.replay`: ``occpos zones check``: a positions file replayed through the monitor.
* :mod:`occpos.zones.coverage`: which floor around each zone the cameras see (the 'coverage' fault cause).
* :mod:`occpos.zones.view`: the live zone snapshot the outputs publish, and the state codes.
* :mod:`occpos.zones.opcua_server`, :mod:`occpos.zones.modbus_server`: the PLC outputs, each in its own thread
  and event loop (:mod:`occpos.zones.serve_thread`); the MQTT output and the live consumer are in
  :mod:`occpos.app.zone_mqtt` and :mod:`occpos.app.zone_live` (docs/zones_outputs.md).
"""
