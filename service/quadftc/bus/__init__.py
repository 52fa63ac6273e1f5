"""The Zenoh transport of quadftc (issue 4): the plant and the controller as separate participants.

keys        key expressions, one place (PREFIX = "quadftc/@v1")
messages    the bus's message types (frozen dataclasses)
codec       wire formats: the schema document, encode/decode, CodecError, RejectCounter
session     BusConfig -> zenoh.Config, open_session, free ports, RTT measurement
inbox       FIFO receive with deadlines (low latency, no polling)
lockstep    the protocol (run request, lock-step, real-time, watchdog) and shared pieces
plant_node  PlantRun / PlantNode, FmuFactory, `quadftc plant`
ctrl_node   ControllerRun / OuterNode, request_run, wait_for_plant
router      `quadftc router`
embedded    fly_embedded: plant node + controller on loopback, the embedded default
toy         a toy plant and controller, the in-process reference loop, process entry points
bench       the two-process lock-step benchmark
"""
