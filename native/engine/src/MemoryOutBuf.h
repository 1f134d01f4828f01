// Internal: a seekable output stream buffer into memory, for OpenVDB's archive writer (which seeks back
// to fill in each grid's offsets), so that a small archive's bytes are known once written: the file's
// bytes read back are then compared with them (VdbFile.cc).
#pragma once

#include <algorithm>
#include <cstring>
#include <ios>
#include <streambuf>
#include <utility>
#include <vector>

namespace snow::_internal {

/// Collects what is written, at the position last sought to, in bytes(). Why not std::ostringstream:
/// its str() copies the bytes once more.
class MemoryOutBuf : public std::streambuf
{
public:
    explicit MemoryOutBuf(std::size_t reserve = 0) { mBytes.reserve(reserve); }

    /// Everything written, as positioned by the seeks.
    const std::vector<char>& bytes() const { return mBytes; }
    /// The bytes, moved out (the buffer is then empty).
    std::vector<char> release()
    {
        mPos = 0;
        return std::move(mBytes);
    }

protected:
    int_type overflow(int_type c) override
    {
        if (traits_type::eq_int_type(c, traits_type::eof())) return traits_type::not_eof(c);
        const char byte = traits_type::to_char_type(c);
        put(&byte, 1);
        return c;
    }

    std::streamsize xsputn(const char* s, std::streamsize n) override
    {
        put(s, std::size_t(n));
        return n;
    }

    pos_type seekoff(off_type off, std::ios_base::seekdir dir, std::ios_base::openmode which) override
    {
        if (!(which & std::ios_base::out)) return pos_type(off_type(-1));
        const off_type base = dir == std::ios_base::beg ? 0 : dir == std::ios_base::cur ? mPos : off_type(mBytes.size());
        const off_type to = base + off;
        if (to < 0 || to > off_type(mBytes.size())) return pos_type(off_type(-1));
        mPos = to;
        return pos_type(to);
    }

    pos_type seekpos(pos_type pos, std::ios_base::openmode which) override
    {
        return seekoff(off_type(pos), std::ios_base::beg, which);
    }

private:
    void put(const char* s, std::size_t n)
    {
        const std::size_t at = std::size_t(mPos);
        if (at + n > mBytes.size()) mBytes.resize(at + n);
        std::memcpy(mBytes.data() + at, s, n);
        mPos += off_type(n);
    }

    std::vector<char> mBytes;
    off_type mPos = 0;
};

} // namespace snow::_internal
