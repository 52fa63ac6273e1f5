"""The Zenoh transport of quadftc: the plant and the controller as separate participants. Transport
only: the plant and the controller loops are given to it (a PlantFactory, outer/inner callables).

keys        key expressions, one place (PREFIX = "quadftc/@v1")
messages    the bus's message types (frozen dataclasses)
codec       wire formats: the schema document, encode/decode, CodecError, RejectCounter
session     BusConfig -> zenoh.Config, open_session, free ports, RTT measurement
inbox       FIFO receive with deadlines (low latency, no polling)
lockstep    the protocol (run request, lock-step, real-time, watchdog) and shared pieces
plant_node  PlantRun / PlantNode: a plant on the bus
chaos       deliberate drops and delays of the commands into a plant node
ctrl_node   ControllerRun / OuterNode, request_run, wait_for_plant
directory   the plant nodes currently on the bus
router      the router session's configuration
embedded    fly_embedded: plant node + controller on loopback, the embedded default
affinity    CPU pinning for batch lock-step runs
"""
