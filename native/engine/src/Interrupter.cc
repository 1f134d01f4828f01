#include "snow/Interrupter.h"

#include "snow/Error.h"

namespace snow {

void throwIfCanceled(Interrupter* interrupter, int percent)
{
    if (interrupter && interrupter->wasInterrupted(percent)) throw Cancelled();
}

} // namespace snow
