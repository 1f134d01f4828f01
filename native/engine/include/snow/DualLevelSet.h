// The paper's dual level set (section 4): a static solid phi_S and a dynamic snow surface phi_D that
// starts as a copy of it. The snow layer is the CSG difference phi_D - phi_S.
#pragma once

#include <openvdb/openvdb.h>

namespace snow {

/// Holds phi_S ("solid") and phi_D ("surface"); both share one transform.
class DualLevelSet
{
public:
    /// Start with no snow: the surface is a deep copy of @a solid.
    explicit DualLevelSet(openvdb::FloatGrid::Ptr solid);
    /// Restore a saved pair; throws InvalidInput when the transforms differ.
    DualLevelSet(openvdb::FloatGrid::Ptr solid, openvdb::FloatGrid::Ptr surface);

    const openvdb::FloatGrid::Ptr& solid() const { return mSolid; }
    const openvdb::FloatGrid::Ptr& surface() const { return mSurface; }

    /// The snow alone, phi_D - phi_S, as a new level set named "snow"; both inputs stay intact.
    openvdb::FloatGrid::Ptr snowLayer() const;

private:
    openvdb::FloatGrid::Ptr mSolid;
    openvdb::FloatGrid::Ptr mSurface;
};

} // namespace snow
