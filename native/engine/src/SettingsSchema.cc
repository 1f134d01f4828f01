#include "snow/SettingsSchema.h"

#include "snow/Error.h"

#include <cmath>
#include <cstdio>
#include <limits>

namespace snow {

namespace {

using Kind = SettingSpec::Kind;

/// A Float or Int row read and written by @a get / @a set (SNOW_FIELD makes both from a field). An Int's
/// bounds come as doubles; a maximum past 9.2e18 stands for INT64_MAX, which a double cannot hold.
template<typename Get, typename Set>
SettingSpec number(std::string name, Kind kind, double min, double max, std::string unit, std::string doc,
                   Get get, Set set)
{
    SettingSpec s;
    s.name = std::move(name);
    s.kind = kind;
    s.min = min;
    s.max = max;
    s.unit = std::move(unit);
    s.doc = std::move(doc);
    if (kind == Kind::Int) {
        s.minInt = std::int64_t(min);
        s.maxInt = max >= 9.2e18 ? std::numeric_limits<std::int64_t>::max() : std::int64_t(max);
        s.getInt = [get](const BuildupSettings& b) { return std::int64_t(get(b)); };
        s.setInt = [set](BuildupSettings& b, std::int64_t v) { set(b, v); };
    } else {
        s.get = [get](const BuildupSettings& b) { return double(get(b)); };
        s.set = [set](BuildupSettings& b, double v) { set(b, v); };
    }
    return s;
}

#define SNOW_FIELD(expr) [](const BuildupSettings& b) { return b.expr; }, \
                         [](BuildupSettings& b, auto v) { b.expr = decltype(b.expr)(v); }

std::vector<SettingSpec> makeSchema()
{
    std::vector<SettingSpec> out;
    out.push_back(number("temperature", Kind::Float, -35.0, 0.0, "degrees C",
                         "air temperature; sets the angle of repose (the formula's range)", SNOW_FIELD(temperature)));
    out.push_back(number("radius", Kind::Float, 1e-4, 100.0, "m", "radius of a snow package, the smallest feature of the snow",
                         SNOW_FIELD(radius)));
    out.push_back(number("alpha", Kind::Float, 1e-3, 1.0, "", "a deposit's shape: the part of its radius with a rounded top",
                         SNOW_FIELD(alpha)));
    out.push_back(number("snowfall", Kind::Float, 0.0, 100.0, "m", "depth of snow falling per frame on open level ground",
                         SNOW_FIELD(snowfall)));
    out.push_back(number("terminal_speed", Kind::Float, 0.05, 10.0, "m/s", "fall speed of snow in still air",
                         SNOW_FIELD(terminalSpeed)));
    out.push_back(number("buffer_size", Kind::Int, 1, 1 << 20, "", "deposits applied between two re-initializations",
                         SNOW_FIELD(bufferSize)));
    out.push_back(number("seed", Kind::Int, 0, 9223372036854775807.0, "", "random seed: the same seed gives the same snow",
                         SNOW_FIELD(seed)));
    out.push_back(number("min_package_volume", Kind::Float, 0.0, 1e6, "m^3",
                         "remainders this small are dropped (0: a quarter of a voxel's volume)", SNOW_FIELD(minPackageVolume)));
    out.push_back(number("max_steps", Kind::Int, 10, 1e9, "", "steps a package may take before it counts as lost",
                         SNOW_FIELD(maxSteps)));
    SettingSpec domain;
    domain.name = "deposit_domain";
    domain.kind = Kind::Choice;
    domain.doc = "how a stable place turns a package into snow (README, \"Deposit rule\")";
    domain.choices = {"hold", "package_sphere", "fit_volume"};
    domain.getChoice = [](const BuildupSettings& b) { return depositDomainName(b.depositDomain); };
    domain.setChoice = [](BuildupSettings& b, const std::string& v) { b.depositDomain = depositDomainFromName(v); };
    out.push_back(std::move(domain));
    out.push_back(number("wind_speed", Kind::Float, 0.0, 100.0, "m/s", "speed of the wind far from the objects (0: still air)",
                         SNOW_FIELD(wind.speed)));
    out.push_back(number("wind_direction", Kind::Float, -360.0, 360.0, "degrees",
                         "azimuth the wind blows towards, counter-clockwise from +X", SNOW_FIELD(wind.direction)));
    out.push_back(number("wind_resolution", Kind::Int, 8, 512, "cells", "wind cells along the scene's longest axis",
                         SNOW_FIELD(wind.resolution)));
    out.push_back(number("wind_padding", Kind::Float, 0.0, 4.0, "", "air around the scene, as a fraction of its longest side",
                         SNOW_FIELD(wind.padding)));
    // 0 never converges; with many iterations a bake would run for hours.
    out.push_back(number("wind_tolerance", Kind::Float, 1e-4, 1.0, "",
                         "steady wind: the largest velocity change per iteration, relative to the wind speed",
                         SNOW_FIELD(wind.tolerance)));
    out.push_back(number("wind_max_iterations", Kind::Int, 1, 1000, "", "iterations of the first wind solve",
                         SNOW_FIELD(wind.maxIterations)));
    out.push_back(number("flutter", Kind::Float, 0.0, 10.0, "m/s", "amplitude of seeded random gusts on falling snow",
                         SNOW_FIELD(flutter)));
    return out;
}

#undef SNOW_FIELD

std::string format(double v)
{
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.6g", v);
    return buf;
}

} // namespace

std::string SettingSpec::describeRange() const
{
    if (kind == Kind::Choice) {
        std::string out;
        for (const std::string& c : choices) out += (out.empty() ? "'" : ", '") + c + "'";
        return "one of " + out;
    }
    const std::string range = kind == Kind::Int ? "[" + std::to_string(minInt) + ", " + std::to_string(maxInt) + "]"
                                                : "[" + format(min) + ", " + format(max) + "]";
    return range + (unit.empty() ? "" : " " + unit);
}

const std::vector<SettingSpec>& settingsSchema()
{
    static const std::vector<SettingSpec> schema = makeSchema();
    return schema;
}

const SettingSpec& settingSpec(const std::string& name)
{
    std::string names;
    for (const SettingSpec& s : settingsSchema()) {
        if (s.name == name) return s;
        names += (names.empty() ? "" : ", ") + s.name;
    }
    throw InvalidInput("unknown setting '" + name + "'; the settings are " + names);
}

std::string depositDomainName(DepositDomain domain)
{
    switch (domain) {
    case DepositDomain::PackageSphere: return "package_sphere";
    case DepositDomain::FitVolume: return "fit_volume";
    case DepositDomain::Hold: break;
    }
    return "hold";
}

DepositDomain depositDomainFromName(const std::string& name)
{
    if (name == "hold") return DepositDomain::Hold;
    if (name == "package_sphere") return DepositDomain::PackageSphere;
    if (name == "fit_volume") return DepositDomain::FitVolume;
    throw InvalidInput("setting 'deposit_domain' is '" + name + "' but must be " +
                       settingSpec("deposit_domain").describeRange());
}

namespace {

void validate(const BuildupSettings& settings, bool windOnly)
{
    for (const SettingSpec& s : settingsSchema()) {
        if (s.kind == Kind::Choice) continue;  // an enum cannot hold a bad value
        if (windOnly && s.name.rfind("wind_", 0) != 0) continue;
        if (s.kind == Kind::Int) {
            const std::int64_t v = s.getInt(settings);
            if (v < s.minInt || v > s.maxInt) {
                throw InvalidInput("setting '" + s.name + "' is " + std::to_string(v) + " but must be on " +
                                   s.describeRange());
            }
            continue;
        }
        const double v = s.get(settings);
        if (!std::isfinite(v) || v < s.min || v > s.max) {
            throw InvalidInput("setting '" + s.name + "' is " + format(v) + " but must be on " + s.describeRange());
        }
    }
}

} // namespace

void validateSettings(const BuildupSettings& settings) { validate(settings, false); }

void validateWindSettings(const WindSettings& wind)
{
    BuildupSettings settings;
    settings.wind = wind;
    validate(settings, true);
}

} // namespace snow
