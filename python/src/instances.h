#pragma once
// cutrace.InstancedScene: two-level scenes in Python (docs/instancing.md) — meshes stored once,
// placed by instances (3×4 transform, visibility mask), traced by an instanced Tracer.
#include <nanobind/nanobind.h>

namespace cutrace::py {

/// Adds cutrace.InstancedScene to the module (after Scene is bound).
void register_instances(nanobind::module_& m);

}  // namespace cutrace::py
