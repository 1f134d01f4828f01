// Internal: a buffered, seekable output stream buffer over a file descriptor we opened ourselves, for
// OpenVDB's archive writer, which seeks back to fill in each grid's offsets.
#pragma once

#include <algorithm>
#include <cerrno>
#include <cstddef>
#include <ios>
#include <streambuf>
#include <vector>
#include <unistd.h>

namespace snow::_internal {

/// Writes to @a fd (not owned, not closed) through a buffer of @a bufferBytes. Why not a string stream
/// filled first and written after: the archive of a 512^3 frame (106 MB) then lay in memory two or three
/// times over (the stream's growth and the copy its str() makes), and a bake's peak memory was its
/// write's. Why not std::filebuf: it opens the path itself, and the file must be one opened with
/// O_EXCL | O_NOFOLLOW. A failed write is kept (error()), not thrown: OpenVDB writes on regardless, and
/// the caller turns the first error into a message once the archive is done.
class FileOutBuf : public std::streambuf
{
public:
    explicit FileOutBuf(int fd, std::size_t bufferBytes = std::size_t(1) << 20) : mFd(fd), mBuffer(bufferBytes)
    {
        setp(mBuffer.data(), mBuffer.data() + mBuffer.size());
    }

    /// Writes out what is buffered; false (with error() set) where a write failed, now or before.
    bool finish() { return drain(); }
    /// The errno of the first failed write or seek; 0 if none.
    int error() const { return mError; }
    /// The file's length as written so far (the furthest byte reached, buffered ones included).
    std::streamoff size() const { return std::max(mEnd, mBase + (pptr() - pbase())); }

protected:
    int_type overflow(int_type c) override
    {
        if (!drain()) return traits_type::eof();
        if (!traits_type::eq_int_type(c, traits_type::eof())) {
            *pptr() = traits_type::to_char_type(c);
            pbump(1);
        }
        return traits_type::not_eof(c);
    }

    std::streamsize xsputn(const char* s, std::streamsize n) override
    {
        if (n > epptr() - pptr() && !drain()) return 0;
        if (n <= epptr() - pptr()) {
            std::copy(s, s + n, pptr());
            pbump(int(n));
            return n;
        }
        // Larger than the whole buffer: written straight out.
        if (!writeOut(s, std::size_t(n))) return 0;
        mBase += n;
        mEnd = std::max(mEnd, mBase);
        return n;
    }

    int sync() override { return drain() ? 0 : -1; }

    pos_type seekoff(off_type off, std::ios_base::seekdir dir, std::ios_base::openmode which) override
    {
        if (!(which & std::ios_base::out)) return pos_type(off_type(-1));
        const off_type here = mBase + (pptr() - pbase());
        if (dir == std::ios_base::cur && off == 0) return pos_type(here);  // tellp(): no write needed
        if (!drain()) return pos_type(off_type(-1));
        const off_type to = (dir == std::ios_base::beg ? 0 : dir == std::ios_base::cur ? here : mEnd) + off;
        if (to < 0 || ::lseek(mFd, to, SEEK_SET) != to) {
            if (mError == 0) mError = to < 0 ? EINVAL : errno;
            return pos_type(off_type(-1));
        }
        mBase = to;
        return pos_type(to);
    }

    pos_type seekpos(pos_type pos, std::ios_base::openmode which) override
    {
        return seekoff(off_type(pos), std::ios_base::beg, which);
    }

private:
    bool writeOut(const char* p, std::size_t n)
    {
        while (n > 0) {
            const ssize_t w = ::write(mFd, p, n);
            if (w < 0 && errno == EINTR) continue;
            if (w <= 0) {
                if (mError == 0) mError = w < 0 ? errno : ENOSPC;
                return false;
            }
            p += w;
            n -= std::size_t(w);
        }
        return true;
    }

    /// The buffer written out at the current position, and emptied.
    bool drain()
    {
        const std::ptrdiff_t n = pptr() - pbase();
        if (n > 0) {
            if (!writeOut(pbase(), std::size_t(n))) return false;
            mBase += n;
            mEnd = std::max(mEnd, mBase);
        }
        setp(mBuffer.data(), mBuffer.data() + mBuffer.size());
        return mError == 0;
    }

    int mFd;
    std::vector<char> mBuffer;
    off_type mBase = 0;  ///< the file offset of the buffer's first byte
    off_type mEnd = 0;   ///< the furthest byte written out
    int mError = 0;
};

} // namespace snow::_internal
