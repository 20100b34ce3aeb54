{# USES_VARIABLES { N } #}
{# cx_bodysize: Brian2's cpp_standalone threshold.cpp (2.9), with a blocked scan.
   Spikes are rare: each block of 64 neurons is first tested as a whole, in a loop without
   stores that the compiler vectorises, and scanned for its spikes only if one crossed.
   The spikes found, and their order, are those of Brian2's template. #}
{% extends 'common_group.cpp' %}
{% block maincode %}
    //// MAIN CODE ////////////
    // scalar code
    const int _vectorisation_idx = -1;
    {{scalar_code|autoindent}}

    {% set _eventspace = get_array_name(eventspace_variable) %}

    long _count = 0;
    for(size_t _base=0; _base<N; _base+=64)
    {
        const size_t _end = _base + 64 < (size_t)N ? _base + 64 : (size_t)N;
        char _any = 0;
        for(size_t _idx=_base; _idx<_end; _idx++)
        {
            const size_t _vectorisation_idx = _idx;
            {{vector_code|autoindent}}
            _any |= _cond;
        }
        if(!_any)
            continue;
        for(size_t _idx=_base; _idx<_end; _idx++)
        {
            const size_t _vectorisation_idx = _idx;
            {{vector_code|autoindent}}
            if(_cond) {
                {{_eventspace}}[_count++] = _idx;
                {% if _uses_refractory %}
                {{not_refractory}}[_idx] = false;
                {{lastspike}}[_idx] = {{t}};
                {% endif %}
            }
        }
    }
    {{_eventspace}}[N] = _count;
{% endblock %}

{% block after_code %}
{% set _eventspace = get_array_name(eventspace_variable) %}
{{_eventspace}}[N] = 0;  // Note that this is not an off-by-1-error: the array has N+1 elements
{% endblock %}
