// The thin pybind11 layer over the engine: numpy in and out with shape and dtype checks, the GIL
// released around every long call, engine exceptions mapped onto Python ones. No logic lives here.
#include "snow/AngleOfRepose.h"
#include "snow/Buildup.h"
#include "snow/DualLevelSet.h"
#include "snow/Error.h"
#include "snow/Interrupter.h"
#include "snow/Measure.h"
#include "snow/Mesh.h"
#include "snow/Meshing.h"
#include "snow/ScanConvert.h"
#include "snow/SettingsSchema.h"
#include "snow/StickMask.h"
#include "snow/ShapeFunction.h"
#include "snow/VdbFile.h"

#include <openvdb/tools/Statistics.h>

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <array>
#include <deque>
#include <string>
#include <vector>

namespace py = pybind11;
using openvdb::FloatGrid;

namespace {

using Release = py::call_guard<py::gil_scoped_release>;

std::string dtypeName(const py::array& a) { return py::str(a.dtype()).cast<std::string>(); }

void requireShape(const py::array& a, py::ssize_t columns, const std::string& what)
{
    if (a.ndim() != 2 || a.shape(1) != columns) {
        std::string shape = "(";
        for (py::ssize_t d = 0; d < a.ndim(); ++d) shape += (d ? ", " : "") + std::to_string(a.shape(d));
        throw snow::InvalidInput(what + " must have shape (N, " + std::to_string(columns) + "), got " +
                                 shape + (a.ndim() == 1 ? ",)" : ")"));
    }
}

std::vector<openvdb::Vec3s> toPoints(const py::object& obj, const std::string& what)
{
    const py::array a = py::array::ensure(obj);
    if (!a) throw snow::InvalidInput(what + " must be an array of shape (N, 3)");
    requireShape(a, 3, what);
    const char kind = a.dtype().kind();
    if (kind != 'f' && kind != 'i' && kind != 'u') {
        throw snow::InvalidInput(what + " must be a float array, got dtype " + dtypeName(a));
    }
    auto values = py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(a);
    auto view = values.unchecked<2>();
    std::vector<openvdb::Vec3s> points(size_t(view.shape(0)));
    for (py::ssize_t i = 0; i < view.shape(0); ++i) points[i] = {view(i, 0), view(i, 1), view(i, 2)};
    return points;
}

template<typename FaceT, int Corners>
std::vector<FaceT> toFaces(const py::object& obj, const std::string& what)
{
    std::vector<FaceT> faces;
    if (obj.is_none()) return faces;
    const py::array a = py::array::ensure(obj);
    if (!a) throw snow::InvalidInput(what + " must be an integer array");
    if (a.size() == 0) return faces;
    requireShape(a, Corners, what);
    if (a.dtype().kind() != 'i' && a.dtype().kind() != 'u') {
        throw snow::InvalidInput(what + " must be an integer array, got dtype " + dtypeName(a));
    }
    // Unsigned indices are read as unsigned: 2^63 is a huge index, not a negative one.
    auto copy = [&](auto tag) {
        using T = decltype(tag);
        auto values = py::array_t<T, py::array::c_style | py::array::forcecast>::ensure(a);
        auto view = values.template unchecked<2>();
        faces.resize(size_t(view.shape(0)));
        for (py::ssize_t f = 0; f < view.shape(0); ++f) {
            for (int c = 0; c < Corners; ++c) {
                const T index = view(f, c);
                if (index < 0 || static_cast<unsigned long long>(index) > 0xFFFFFFFEULL) {
                    throw snow::InvalidInput(what + ": face " + std::to_string(f) + " has index " +
                                             std::to_string(index) + ", outside the vertex array");
                }
                faces[size_t(f)][c] = openvdb::Index32(index);
            }
        }
    };
    if (a.dtype().kind() == 'u') {
        copy(static_cast<unsigned long long>(0));
    } else {
        copy(static_cast<long long>(0));
    }
    return faces;
}

std::vector<std::uint8_t> toSticks(const py::object& obj, const std::string& what)
{
    std::vector<std::uint8_t> sticks;
    if (obj.is_none()) return sticks;
    const py::array a = py::array::ensure(obj);
    if (!a || a.ndim() != 1) throw snow::InvalidInput(what + " must be a one-dimensional array, one flag per face");
    const char kind = a.dtype().kind();
    if (kind != 'b' && kind != 'i' && kind != 'u') {
        throw snow::InvalidInput(what + " must hold booleans (or 0 and 1), got dtype " + dtypeName(a));
    }
    auto values = py::array_t<long long, py::array::c_style | py::array::forcecast>::ensure(a);
    auto view = values.unchecked<1>();
    sticks.resize(size_t(view.shape(0)));
    for (py::ssize_t i = 0; i < view.shape(0); ++i) sticks[size_t(i)] = view(i) != 0;
    return sticks;
}

snow::Mesh makeMesh(const std::string& name, const py::object& vertices, const py::object& triangles,
                    const py::object& quads, const py::object& sticks)
{
    const std::string prefix = "mesh '" + name + "': ";
    snow::Mesh mesh;
    mesh.name = name;
    mesh.points = toPoints(vertices, prefix + "vertices");
    mesh.triangles = toFaces<openvdb::Vec3I, 3>(triangles, prefix + "triangles");
    mesh.quads = toFaces<openvdb::Vec4I, 4>(quads, prefix + "quads");
    mesh.sticks = toSticks(sticks, prefix + "sticks");
    snow::validateMesh(mesh);
    return mesh;
}

py::tuple meshToNumpy(const snow::TriangleMesh& mesh)
{
    py::array_t<float> points({py::ssize_t(mesh.points.size()), py::ssize_t(3)});
    py::array_t<int> faces({py::ssize_t(mesh.triangles.size()), py::ssize_t(3)});
    auto p = points.mutable_unchecked<2>();
    auto f = faces.mutable_unchecked<2>();
    for (size_t i = 0; i < mesh.points.size(); ++i)
        for (int c = 0; c < 3; ++c) p(py::ssize_t(i), c) = mesh.points[i][c];
    for (size_t i = 0; i < mesh.triangles.size(); ++i)
        for (int c = 0; c < 3; ++c) f(py::ssize_t(i), c) = int(mesh.triangles[i][c]);
    return py::make_tuple(points, faces);
}

openvdb::MetaMap toMetaMap(const py::dict& meta)
{
    openvdb::MetaMap map;
    for (auto item : meta) {
        const std::string key = py::str(item.first);
        const py::handle value = item.second;
        if (py::isinstance<py::bool_>(value)) {
            map.insertMeta(key, openvdb::BoolMetadata(value.cast<bool>()));
        } else if (py::isinstance<py::int_>(value)) {
            map.insertMeta(key, openvdb::Int64Metadata(value.cast<int64_t>()));
        } else if (py::isinstance<py::float_>(value)) {
            map.insertMeta(key, openvdb::DoubleMetadata(value.cast<double>()));
        } else if (py::isinstance<py::str>(value)) {
            map.insertMeta(key, openvdb::StringMetadata(value.cast<std::string>()));
        } else {
            throw py::type_error("metadata '" + key + "' must be a bool, int, float or str, got " +
                                 py::str(value.get_type()).cast<std::string>() +
                                 "; encode structured values as JSON text");
        }
    }
    return map;
}

py::dict fromMetaMap(const openvdb::MetaMap& map)
{
    py::dict out;
    for (auto it = map.beginMeta(); it != map.endMeta(); ++it) {
        const openvdb::Metadata& m = *it->second;
        const char* key = it->first.c_str();
        if (auto* b = dynamic_cast<const openvdb::BoolMetadata*>(&m)) out[key] = b->value();
        else if (auto* i = dynamic_cast<const openvdb::Int64Metadata*>(&m)) out[key] = i->value();
        else if (auto* i32 = dynamic_cast<const openvdb::Int32Metadata*>(&m)) out[key] = i32->value();
        else if (auto* d = dynamic_cast<const openvdb::DoubleMetadata*>(&m)) out[key] = d->value();
        else if (auto* f = dynamic_cast<const openvdb::FloatMetadata*>(&m)) out[key] = f->value();
        else if (auto* s = dynamic_cast<const openvdb::StringMetadata*>(&m)) out[key] = s->value();
        else out[key] = m.str();
    }
    return out;
}

py::tuple bounds(const FloatGrid& grid)
{
    const openvdb::CoordBBox box = grid.evalActiveVoxelBoundingBox();
    const openvdb::Vec3d lo = grid.indexToWorld(box.min().asVec3d());
    const openvdb::Vec3d hi = grid.indexToWorld(box.max().asVec3d());
    return py::make_tuple(py::make_tuple(lo[0], lo[1], lo[2]), py::make_tuple(hi[0], hi[1], hi[2]));
}

py::array_t<float> sample(const FloatGrid& grid, const py::object& points)
{
    const auto pts = toPoints(points, "points");
    std::vector<openvdb::Vec3d> world(pts.begin(), pts.end());
    py::array_t<float> values(py::ssize_t(world.size()));
    float* out = values.mutable_data();
    {
        py::gil_scoped_release release;
        snow::sampleWorld(grid, world.data(), world.size(), out);
    }
    return values;
}

py::dict statsToDict(const snow::FrameStats& s)
{
    py::dict d;
    d["frame"] = s.frame;
    d["emitted"] = s.emitted;
    d["deposits"] = s.deposits;
    d["reemitted"] = s.reemitted;
    d["entrained"] = s.entrained;
    d["slid"] = s.slid;
    d["skipped"] = s.skipped;
    d["replanned"] = s.replanned;
    d["lost"] = s.lost;
    d["stuck"] = s.stuck;
    d["remainders"] = s.remainders;
    d["blocked"] = s.blocked;
    d["crossings"] = s.crossings;
    d["batches"] = s.batches;
    d["reinit_voxels"] = s.reinitVoxels;
    d["volume_emitted"] = s.volumeEmitted;
    d["volume_added"] = s.volumeAdded;
    d["volume_deposited"] = s.volumeDeposited;
    d["volume_lost"] = s.volumeLost;
    d["volume_discarded"] = s.volumeDiscarded;
    d["time_emit"] = s.timeEmit;
    d["time_trace"] = s.timeTrace;
    d["time_deposit"] = s.timeDeposit;
    d["time_reinit"] = s.timeReinit;
    d["time_collision"] = s.timeCollision;
    d["time_total"] = s.timeTotal;
    d["wind_solved"] = s.windSolved;
    d["wind_iterations"] = s.wind.iterations;
    d["wind_pressure_iterations"] = s.wind.pressureIterations;
    d["wind_change"] = s.wind.change;
    d["wind_divergence"] = s.wind.maxDivergence;
    d["wind_converged"] = s.wind.converged;
    d["wind_solid_cells"] = s.wind.solidCells;
    d["wind_thin_faces"] = s.wind.thinFaces;
    d["time_wind"] = s.wind.seconds;
    return d;
}

/// A setting's value as Python sees it: float, int or the choice's name.
py::object settingValue(const snow::SettingSpec& spec, const snow::BuildupSettings& s)
{
    switch (spec.kind) {
    case snow::SettingSpec::Kind::Float: return py::float_(spec.get(s));
    case snow::SettingSpec::Kind::Int: return py::int_(spec.getInt(s));
    case snow::SettingSpec::Kind::Choice: break;
    }
    return py::str(spec.getChoice(s));
}

void setSettingValue(const snow::SettingSpec& spec, snow::BuildupSettings& s, const py::object& value)
{
    static const char* wanted[] = {"a number", "a whole number", "a name"};
    const bool isBool = py::isinstance<py::bool_>(value);
    const bool ok = !isBool && (spec.kind == snow::SettingSpec::Kind::Float ? py::isinstance<py::float_>(value) ||
                                                                               py::isinstance<py::int_>(value)
                                : spec.kind == snow::SettingSpec::Kind::Int ? py::isinstance<py::int_>(value)
                                                                            : py::isinstance<py::str>(value));
    if (!ok) {
        throw py::type_error("setting '" + spec.name + "' must be " + wanted[int(spec.kind)] + ", got " +
                             std::string(py::str(py::repr(value))));
    }
    switch (spec.kind) {
    case snow::SettingSpec::Kind::Float: spec.set(s, value.cast<double>()); return;
    case snow::SettingSpec::Kind::Int: {
        const py::int_ big(value);
        if (big < py::int_(spec.minInt) || big > py::int_(spec.maxInt)) {
            throw snow::InvalidInput("setting '" + spec.name + "' is " + std::string(py::str(py::object(big))) +
                                     " but must be on " + spec.describeRange());
        }
        spec.setInt(s, value.cast<std::int64_t>());
        return;
    }
    case snow::SettingSpec::Kind::Choice: spec.setChoice(s, value.cast<std::string>()); return;
    }
}

py::dict settingsToDict(const snow::BuildupSettings& s)
{
    py::dict d;
    for (const snow::SettingSpec& spec : snow::settingsSchema()) d[spec.name.c_str()] = settingValue(spec, s);
    return d;
}

/// settings_schema(): the engine's table of settings, one dict each, in documentation order.
py::list settingsSchemaList()
{
    static const char* kinds[] = {"float", "int", "choice"};
    const snow::BuildupSettings defaults;
    py::list out;
    for (const snow::SettingSpec& spec : snow::settingsSchema()) {
        py::dict d;
        d["name"] = spec.name;
        d["kind"] = kinds[int(spec.kind)];
        d["default"] = settingValue(spec, defaults);
        if (spec.kind == snow::SettingSpec::Kind::Int) {
            d["min"] = py::int_(spec.minInt);
            d["max"] = py::int_(spec.maxInt);
        } else if (spec.kind == snow::SettingSpec::Kind::Float) {
            d["min"] = spec.min;
            d["max"] = spec.max;
        }
        d["unit"] = spec.unit;
        d["doc"] = spec.doc;
        d["cached"] = spec.cached;
        d["choices"] = py::tuple(py::cast(spec.choices));
        d["range"] = spec.describeRange();
        out.append(d);
    }
    return out;
}

void registerExceptions(py::module_& m)
{
    static py::exception<snow::Cancelled> cancelled(m, "Cancelled", PyExc_RuntimeError);
    py::register_exception_translator([](std::exception_ptr p) {
        try {
            if (p) std::rethrow_exception(p);
        } catch (const snow::Cancelled& e) {
            cancelled(e.what());
        } catch (const snow::InvalidInput& e) {
            PyErr_SetString(PyExc_ValueError, e.what());
        } catch (const snow::FileError& e) {
            PyErr_SetString(PyExc_OSError, e.what());
        } catch (const snow::ResourceLimit& e) {
            PyErr_SetString(PyExc_RuntimeError, e.what());
        } catch (const openvdb::Exception& e) {
            PyErr_SetString(PyExc_RuntimeError, (std::string("OpenVDB: ") + e.what()).c_str());
        }
    });
}

} // namespace

PYBIND11_MODULE(_core, m)
{
    m.doc() = "Snow Buildup native engine: level sets, wind and snow buildup on OpenVDB.";
    m.attr("__version__") = snow::projectVersion();
    snow::initializeOpenVdb();
    registerExceptions(m);

    py::class_<snow::Interrupter>(m, "Interrupter")
        .def(py::init<>())
        .def("cancel", &snow::Interrupter::cancel)
        .def("reset", &snow::Interrupter::reset)
        .def_property_readonly("canceled", &snow::Interrupter::canceled)
        .def_property_readonly("percent", &snow::Interrupter::percent);

    py::enum_<snow::OpenMeshPolicy>(m, "OpenMeshPolicy")
        .value("SOLIDIFY", snow::OpenMeshPolicy::Solidify)
        .value("CLOSE_SHELL", snow::OpenMeshPolicy::CloseShell)
        .value("REFUSE", snow::OpenMeshPolicy::Refuse);

    py::class_<snow::Mesh>(m, "Mesh")
        .def(py::init(&makeMesh), py::arg("name"), py::arg("vertices"), py::arg("triangles") = py::none(),
             py::arg("quads") = py::none(), py::arg("sticks") = py::none())
        .def_readonly("name", &snow::Mesh::name)
        .def_property_readonly("non_sticking_faces", [](const snow::Mesh& s) {
            return std::size_t(std::count(s.sticks.begin(), s.sticks.end(), std::uint8_t(0)));
        }, "Faces on which snow does not stick (they still block snow and wind).")
        .def_property_readonly("vertex_count", [](const snow::Mesh& s) { return s.points.size(); })
        .def_property_readonly("triangle_count", [](const snow::Mesh& s) { return s.triangles.size(); })
        .def_property_readonly("quad_count", [](const snow::Mesh& s) { return s.quads.size(); })
        .def_property_readonly("area", &snow::surfaceArea)
        .def("bounds", [](const snow::Mesh& s) {
            const openvdb::BBoxd box = snow::worldBounds(s);
            return py::make_tuple(py::make_tuple(box.min().x(), box.min().y(), box.min().z()),
                                  py::make_tuple(box.max().x(), box.max().y(), box.max().z()));
        }, "World-space (min, max) corners of the mesh's vertices.")
        .def("topology", [](const snow::Mesh& s) {
            const auto t = snow::analyzeTopology(s);
            py::dict d;
            d["edges"] = t.edges;
            d["boundary_edges"] = t.boundaryEdges;
            d["non_manifold_edges"] = t.nonManifoldEdges;
            d["closed"] = t.closed();
            return d;
        })
        .def("__repr__", [](const snow::Mesh& s) {
            return "<snowbuild.Mesh '" + s.name + "' " + std::to_string(s.points.size()) + " vertices>";
        });

    py::class_<FloatGrid, FloatGrid::Ptr>(m, "LevelSet")
        .def_property("name", &FloatGrid::getName, &FloatGrid::setName)
        .def_property_readonly("voxel_size", [](const FloatGrid& g) { return g.voxelSize()[0]; })
        .def_property_readonly("half_width", [](const FloatGrid& g) {
            return double(g.background()) / g.voxelSize()[0];
        })
        .def_property_readonly("active_voxel_count", [](const FloatGrid& g) {
            return g.tree().activeVoxelCount();
        })
        .def_property_readonly("memory_bytes", [](const FloatGrid& g) { return g.memUsage(); })
        .def_property_readonly("is_empty", [](const FloatGrid& g) { return g.tree().activeVoxelCount() == 0; })
        .def("bounds", &bounds, "World-space (min, max) corners of the active voxels' centres.")
        .def("sample", &sample, py::arg("points"), "Trilinear phi at world points (N, 3).")
        .def("volume", &snow::levelSetVolume, Release())
        .def("area", &snow::levelSetArea, Release())
        .def("min_value", [](const FloatGrid& g) { return openvdb::tools::minMax(g.tree()).min(); },
             Release())
        .def("to_mesh", [](const FloatGrid& g, double iso, double adaptivity) {
            snow::TriangleMesh mesh;
            {
                py::gil_scoped_release release;
                mesh = snow::meshLevelSet(g, iso, adaptivity);
            }
            return meshToNumpy(mesh);
        }, py::arg("isovalue") = 0.0, py::arg("adaptivity") = 0.0)
        .def("copy", [](const FloatGrid& g) { return g.deepCopy(); }, Release())
        .def("__repr__", [](const FloatGrid& g) {
            return "<snowbuild.LevelSet '" + g.getName() + "' voxel " + std::to_string(g.voxelSize()[0]) +
                   " m, " + std::to_string(g.tree().activeVoxelCount()) + " active voxels>";
        });

    m.def("estimate_scan_bytes", [](const std::vector<snow::Mesh>& meshes, double voxelSize, double halfWidth) {
        snow::ScanOptions o;
        o.voxelSize = voxelSize;
        o.halfWidthVoxels = halfWidth;
        return snow::estimateScanBytes(meshes, o);
    }, py::arg("meshes"), py::arg("voxel_size"), py::arg("half_width") = 3.0);

    m.def("scan_convert", [](const std::vector<snow::Mesh>& meshes, double voxelSize, double halfWidth,
                             snow::OpenMeshPolicy policy, double solidifyThickness, double shellOffset,
                             double budget, snow::Interrupter* interrupter) {
        snow::ScanOptions o;
        o.voxelSize = voxelSize;
        o.halfWidthVoxels = halfWidth;
        o.openMeshes = policy;
        o.solidifyVoxels = solidifyThickness;
        o.shellOffsetVoxels = shellOffset;
        if (!(budget > 0.0)) throw snow::InvalidInput("memory budget must be a positive number of bytes");
        o.memoryBudgetBytes = budget >= 1.8e19 ? ~std::size_t(0) : std::size_t(budget);
        return snow::scanConvert(meshes, o, interrupter);
    }, py::arg("meshes"), py::arg("voxel_size"), py::arg("half_width") = 3.0,
       py::arg("open_meshes") = snow::OpenMeshPolicy::Solidify, py::arg("solidify_thickness") = 3.0,
       py::arg("shell_offset") = 1.0,
       py::arg("memory_budget") = double(std::size_t(8) << 30), py::arg("interrupter") = nullptr, Release());

    py::class_<openvdb::BoolGrid, openvdb::BoolGrid::Ptr>(m, "VoxelMask")
        .def_property_readonly("name", &openvdb::BoolGrid::getName)
        .def_property_readonly("voxel_size", [](const openvdb::BoolGrid& g) { return g.voxelSize()[0]; })
        .def_property_readonly("active_voxel_count", [](const openvdb::BoolGrid& g) {
            return g.tree().activeVoxelCount();
        })
        .def("__repr__", [](const openvdb::BoolGrid& g) {
            return "<snowbuild.VoxelMask '" + g.getName() + "' " + std::to_string(g.tree().activeVoxelCount()) +
                   " active voxels>";
        });

    m.def("no_stick_mask", [](const std::vector<snow::Mesh>& meshes, double voxelSize, snow::Interrupter* interrupter) {
        return snow::buildNoStickMask(meshes, voxelSize, interrupter);
    }, py::arg("meshes"), py::arg("voxel_size"), py::arg("interrupter") = nullptr, Release(),
       "The voxels next to faces that hold no snow (Mesh sticks), for Simulation(no_stick=...); None when "
       "snow may stick on every face.");

    py::class_<snow::DualLevelSet>(m, "DualLevelSet")
        .def(py::init<FloatGrid::Ptr>(), py::arg("solid"))
        .def(py::init<FloatGrid::Ptr, FloatGrid::Ptr>(), py::arg("solid"), py::arg("surface"))
        .def_property_readonly("solid", &snow::DualLevelSet::solid)
        .def_property_readonly("surface", &snow::DualLevelSet::surface)
        .def("snow_layer", &snow::DualLevelSet::snowLayer, Release());

    m.def("write_vdb", [](const std::string& path, const std::vector<FloatGrid::Ptr>& grids,
                          const py::dict& metadata) {
        const openvdb::MetaMap meta = toMetaMap(metadata);
        openvdb::GridPtrVec vec(grids.begin(), grids.end());
        py::gil_scoped_release release;
        snow::writeVdbAtomic(path, vec, meta);
    }, py::arg("path"), py::arg("grids"), py::arg("metadata") = py::dict());

    m.def("read_vdb", [](const std::string& path, double budget) {
        snow::VdbReadOptions options;
        if (!(budget > 0.0)) throw snow::InvalidInput("memory_budget must be a positive number of bytes");
        options.memoryBudgetBytes = budget >= 1.8e19 ? ~std::size_t(0) : std::size_t(budget);
        snow::VdbContents contents;
        {
            py::gil_scoped_release release;
            contents = snow::readVdb(path, options);
        }
        py::dict grids;
        for (const auto& base : contents.grids) {
            if (auto grid = openvdb::gridPtrCast<FloatGrid>(base)) grids[base->getName().c_str()] = grid;
        }
        return py::make_tuple(grids, fromMetaMap(*contents.meta));
    }, py::arg("path"), py::arg("memory_budget") = double(std::size_t(8) << 30));
    m.def("read_vdb_metadata", [](const std::string& path) {
        openvdb::MetaMap::Ptr meta;
        {
            py::gil_scoped_release release;
            meta = snow::readVdbMetadata(path);
        }
        return fromMetaMap(*meta);
    }, py::arg("path"));
    m.def("angle_of_repose", &snow::angleOfRepose, py::arg("temperature"));
    m.def("shape_height", &snow::ShapeFunction::stableHeight, py::arg("radius"), py::arg("theta"),
          py::arg("theta_aor"));
    m.def("shape_volume", [](double r, double h, double alpha) {
        return snow::ShapeFunction{r, h, alpha}.volume();
    }, py::arg("radius"), py::arg("height"), py::arg("alpha") = 0.8);
    m.def("required_half_width", &snow::Simulation::requiredHalfWidth, py::arg("radius"),
          py::arg("voxel_size"));
    m.def("estimate_collision_bytes", &snow::Simulation::estimateCollisionBytes, py::arg("meshes"),
          py::arg("voxel_size"), py::arg("radius"));
    m.def("set_thread_count", &snow::setThreadCount, py::arg("n"));

    py::class_<snow::WindField, std::shared_ptr<snow::WindField>>(m, "WindField")
        .def(py::init([](const FloatGrid& solid, const snow::BuildupSettings& s, const FloatGrid* surface) {
            auto field = std::make_shared<snow::WindField>(snow::WindField::sceneBounds(solid), s.wind);
            field->classify(surface ? *surface : solid);
            return field;
        }), py::arg("solid"), py::arg("settings"), py::arg("surface") = nullptr,
           "The wind field a Simulation of this solid solves: its domain around phi_S, its solid cells "
           "those of surface (phi_D; the solid itself when not given).")
        .def("solve", [](snow::WindField& w, snow::Interrupter* interrupter) {
            snow::WindSolveStats st;
            {
                py::gil_scoped_release release;
                st = w.solve(interrupter);
            }
            py::dict d;
            d["iterations"] = st.iterations;
            d["pressure_iterations"] = st.pressureIterations;
            d["change"] = st.change;
            d["max_divergence"] = st.maxDivergence;
            d["converged"] = st.converged;
            d["solid_cells"] = st.solidCells;
            d["thin_faces"] = st.thinFaces;
            d["seconds"] = st.seconds;
            return d;
        }, py::arg("interrupter") = nullptr)
        .def("velocity", [](const snow::WindField& w, const py::object& points) {
            const auto pts = toPoints(points, "points");
            for (size_t i = 0; i < pts.size(); ++i) {
                const auto& p = pts[i];
                if (!std::isfinite(p[0]) || !std::isfinite(p[1]) || !std::isfinite(p[2])) {
                    throw py::value_error("points: row " + std::to_string(i) + " has a NaN or infinite "
                                          "coordinate; the wind is defined at finite points only");
                }
            }
            py::array_t<double> out({py::ssize_t(pts.size()), py::ssize_t(3)});
            auto v = out.mutable_unchecked<2>();
            for (size_t i = 0; i < pts.size(); ++i) {
                const openvdb::Vec3d u = w.velocity(openvdb::Vec3d(pts[i]));
                for (int c = 0; c < 3; ++c) v(py::ssize_t(i), c) = u[c];
            }
            return out;
        }, py::arg("points"))
        .def_property_readonly("cell_size", &snow::WindField::cellSize)
        .def_property_readonly("dims", [](const snow::WindField& w) {
            const auto d = w.dims();
            return py::make_tuple(d[0], d[1], d[2]);
        })
        .def_property_readonly("origin", [](const snow::WindField& w) {
            const auto& o = w.origin();
            return py::make_tuple(o[0], o[1], o[2]);
        })
        .def("max_divergence", &snow::WindField::maxDivergence)
        .def("closed_faces", [](const snow::WindField& w, int axis) {
            if (axis < 0 || axis > 2) throw py::value_error("axis must be 0, 1 or 2");
            const auto d = w.dims();
            const int n[3] = {d[0] + (axis == 0), d[1] + (axis == 1), d[2] + (axis == 2)};
            py::array_t<bool> out({py::ssize_t(n[0]), py::ssize_t(n[1]), py::ssize_t(n[2])});
            auto v = out.mutable_unchecked<3>();
            for (int i = 0; i < n[0]; ++i)
                for (int j = 0; j < n[1]; ++j)
                    for (int k = 0; k < n[2]; ++k) v(i, j, k) = w.isClosed(axis, i, j, k);
            return out;
        }, py::arg("axis"), "Which faces normal to the axis no air passes, indexed [i, j, k] (face i lies "
                            "between cells i-1 and i along that axis).");

    py::class_<snow::BuildupSettings> settings(m, "BuildupSettings");
    // One property per row of the engine's settings table (SettingsSchema.h), so a setting is declared
    // once; settings_schema() gives the table itself.
    static std::deque<std::string> docs;  // pybind11 keeps the pointers
    for (const snow::SettingSpec& spec : snow::settingsSchema()) {
        const snow::SettingSpec* row = &spec;  // the table is static: the pointer outlives the module
        docs.push_back(spec.doc + " (" + spec.describeRange() + ")");
        settings.def_property(spec.name.c_str(),
            py::cpp_function([row](const snow::BuildupSettings& s) { return settingValue(*row, s); }),
            py::cpp_function([row](snow::BuildupSettings& s, const py::object& v) { setSettingValue(*row, s, v); }),
            docs.back().c_str());
    }
    m.def("settings_schema", &settingsSchemaList,
          "The engine's settings: name, kind, default, min, max (inclusive), unit, doc, cached, choices, range.");
    settings
        .def(py::init<>())
        .def("validate", &snow::validateSettings)
        .def("to_dict", &settingsToDict);

    py::class_<snow::Simulation>(m, "Simulation")
        .def(py::init([](FloatGrid::Ptr solid, const snow::BuildupSettings& s, openvdb::BoolGrid::Ptr noStick) {
            snow::Simulation sim(std::move(solid), s);
            sim.setNoStickMask(std::move(noStick));
            return sim;
        }), py::arg("solid"), py::arg("settings"), py::arg("no_stick") = nullptr)
        .def_static("restore", [](FloatGrid::Ptr solid, FloatGrid::Ptr surface, const snow::BuildupSettings& s,
                                  int frame, double carry, const std::vector<FloatGrid::Ptr>& wind,
                                  openvdb::BoolGrid::Ptr noStick) {
            snow::Simulation sim(std::move(solid), std::move(surface), s, frame, carry,
                                 openvdb::GridPtrVec(wind.begin(), wind.end()));
            sim.setNoStickMask(std::move(noStick));
            return sim;
        }, py::arg("solid"), py::arg("surface"), py::arg("settings"), py::arg("frame"),
           py::arg("emission_carry"), py::arg("wind_state") = std::vector<FloatGrid::Ptr>(),
           py::arg("no_stick") = nullptr)
        .def_property_readonly("no_stick", &snow::Simulation::noStickMask)
        .def("sticks_at", [](const snow::Simulation& sim, const py::object& points) {
            const auto pts = toPoints(points, "points");
            py::array_t<bool> out(py::ssize_t(pts.size()));
            bool* v = out.mutable_data();
            for (size_t i = 0; i < pts.size(); ++i) {
                v[i] = !sim.noStickMask() || snow::sticksAt(*sim.noStickMask(), *sim.solid(), openvdb::Vec3d(pts[i]));
            }
            return out;
        }, py::arg("points"), "Whether snow landing at each world point (N, 3) may stay there: false on the "
                              "bare surface of a face that holds no snow.")
        .def("wind_state", [](const snow::Simulation& sim) {
            std::vector<FloatGrid::Ptr> out;
            for (const auto& g : sim.windState()) out.push_back(openvdb::gridPtrCast<FloatGrid>(g));
            return out;
        }, Release(), "Grids wind_x, wind_y, wind_z, wind_p, wind_solid to save with a frame (empty in still air).")
        .def_property_readonly("frame", &snow::Simulation::frame)
        .def_property_readonly("emission_carry", &snow::Simulation::emissionCarry)
        .def_property_readonly("settings", &snow::Simulation::settings)
        .def_property_readonly("solid", &snow::Simulation::solid)
        .def_property_readonly("surface", &snow::Simulation::surface)
        .def("snow_layer", [](const snow::Simulation& sim) {
            return snow::DualLevelSet(sim.solid(), sim.surface()).snowLayer();
        }, Release())
        .def("run_frame", [](snow::Simulation& sim, snow::Interrupter* interrupter) {
            snow::FrameStats stats;
            {
                py::gil_scoped_release release;
                stats = sim.runFrame(interrupter);
            }
            return statsToDict(stats);
        }, py::arg("interrupter") = nullptr);
}
