"""Cross-checks of raycast_core against Mitsuba 3 (mitsuba_scene, whitted_mitsuba) and Cycles
(cycles_reference), with metrics (compare) and an HTML/JSON report (report). CLI: ``python -m validation``.
Only cycles_reference imports bpy."""
