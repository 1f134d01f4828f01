// The one declaration of every BuildupSettings field as users see it: its name in scene files, the
// panel and the command line, its kind, default, valid range, unit and a one-line doc. Validation, the
// bindings' settings_schema(), the scene-file checks, the add-on's properties and SCENE_FORMAT.md's
// table all come from (or are tested against) this table, so a range is changed in one place.
#pragma once

#include "snow/Buildup.h"

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

namespace snow {

/// One user-facing setting of BuildupSettings.
struct SettingSpec
{
    /// Float and Int carry a number (get/set); Choice one of @a choices (getChoice/setChoice).
    enum class Kind { Float, Int, Choice };

    std::string name;  ///< snake_case: the key in scene files and settings dicts
    Kind kind = Kind::Float;
    double min = 0.0;  ///< inclusive bounds of a Float
    double max = 0.0;
    std::int64_t minInt = 0;  ///< inclusive bounds of an Int (a double cannot hold 2^63 - 1)
    std::int64_t maxInt = 0;
    std::string unit;  ///< "m", "m/s", "degrees C", ... ("" for a plain number)
    std::string doc;   ///< one line, for tooltips, --help and the scene format's table
    /// Whether a baked cache depends on it (every setting does today: each changes the snow).
    bool cached = true;
    std::vector<std::string> choices;  ///< Choice: the names it takes, the default first
    std::function<double(const BuildupSettings&)> get;  ///< Float
    std::function<void(BuildupSettings&, double)> set;
    std::function<std::int64_t(const BuildupSettings&)> getInt;  ///< Int (a seed needs all 63 bits)
    std::function<void(BuildupSettings&, std::int64_t)> setInt;
    std::function<std::string(const BuildupSettings&)> getChoice;  ///< Choice
    std::function<void(BuildupSettings&, const std::string&)> setChoice;

    /// "[0.05, 10] m/s": the range as messages and docs print it.
    std::string describeRange() const;
};

/// Every setting, in the order the documentation lists them.
const std::vector<SettingSpec>& settingsSchema();

/// The setting named @a name; throws InvalidInput listing the valid names when there is none.
const SettingSpec& settingSpec(const std::string& name);

/// Throws InvalidInput naming the first wind_* setting of @a wind out of its range (a WindField made
/// without a Simulation checks its settings with this).
void validateWindSettings(const WindSettings& wind);

/// The name of a DepositDomain as settings spell it ("hold", "package_sphere", "fit_volume").
std::string depositDomainName(DepositDomain domain);

/// The DepositDomain of a name; throws InvalidInput listing the valid names.
DepositDomain depositDomainFromName(const std::string& name);

} // namespace snow
