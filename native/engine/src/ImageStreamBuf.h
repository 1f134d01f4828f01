// Internal: a read-only, seekable stream buffer over bytes in memory (a file's image), for OpenVDB's
// readers, which seek and tell between nearly every read.
#pragma once

#include <ios>
#include <streambuf>
#include <vector>

namespace snow::_internal {

/// Reads @a bytes, which must outlive it, as a seekable input stream's buffer. Why not std::filebuf:
/// reading a 7.6 MB frame through it took 7,600 reads and 15,000 seeks (OpenVDB seeks and tells between
/// its reads, and a seek drops a file buffer's contents, so a larger buffer only re-reads more); and
/// not std::istringstream, which copies the bytes once more.
class ImageStreamBuf : public std::streambuf
{
public:
    explicit ImageStreamBuf(std::vector<char>& bytes)
    {
        setg(bytes.data(), bytes.data(), bytes.data() + bytes.size());
    }

protected:
    pos_type seekoff(off_type off, std::ios_base::seekdir dir, std::ios_base::openmode which) override
    {
        if (!(which & std::ios_base::in)) return pos_type(off_type(-1));
        const off_type size = egptr() - eback();
        const off_type base = dir == std::ios_base::beg ? 0 : dir == std::ios_base::cur ? gptr() - eback() : size;
        const off_type to = base + off;
        if (to < 0 || to > size) return pos_type(off_type(-1));
        setg(eback(), eback() + to, egptr());
        return pos_type(to);
    }

    pos_type seekpos(pos_type pos, std::ios_base::openmode which) override
    {
        return seekoff(off_type(pos), std::ios_base::beg, which);
    }
};

} // namespace snow::_internal
